"""LeRobot plugin shim: importing it registers affordhub's `affordance` policy type (config, policy, processors)."""

import affordhub.policies.affordance  # noqa: F401  (registers PreTrainedConfig type "affordance")
import affordhub.policies.affordance.processor_affordance  # noqa: F401  (registers the frame-pairs processor step)
