"""LeRobot policies shipped by affordhub (one sub-package per policy type)."""
