"""Dataset builders: source readers (one module per format) and the shared LeRobot v3 writer.

Importing the package registers the built-in sources (`ssv2`, `berkeley`, `costar`) in
`dataset_builders.base.SOURCES`; the readers import their decoders (av, h5py, cv2) lazily.
"""

from dataset_builders import berkeley, costar, ssv2  # noqa: F401  (registration side effect)
