"""affordhub: visual affordance prediction for guiding robot exploration.

Importing `affordhub` itself is cheap: it imports no other library. Each extension registers itself where its
ecosystem looks for it:
- `import affordhub.sim` registers the `affordhub/Panda*-v0` environments with gymnasium;
- `import affordhub.policies.affordance` registers the `affordance` policy type with LeRobot (so `make_policy` /
  `get_policy_class` resolve it); lerobot's own CLIs import it through the `lerobot_policy_affordance` plugin.

The layers and what each package offers: docs/ARCHITECTURE.md.
"""

__version__ = "0.1.0"
