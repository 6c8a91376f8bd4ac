"""LeRobot plugin shim: importing it registers affordhub's Panda tasks as lerobot env type `affordhub`."""

import affordhub.evaluation.lerobot_env  # noqa: F401  (registers EnvConfig type "affordhub")
