"""affordhub: visual affordance prediction for guiding robot exploration.

Importing the package registers its extensions with the ecosystem:
- the `affordance` policy type with LeRobot's policy registry (so `make_policy` / `get_policy_class` resolve it),
- the `affordhub/Panda*-v0` environments with gymnasium.
"""

__version__ = "0.1.0"
import affordhub.sim.registration  # noqa: E402,F401  (gymnasium ids affordhub/Panda*-v0)
import affordhub.policies.affordance  # noqa: E402,F401  (LeRobot policy type "affordance")
