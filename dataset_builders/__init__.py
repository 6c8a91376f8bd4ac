"""Dataset builders: source readers (one module per format) and the shared LeRobot v3 writer."""
