"""Session 19: read the episodes of an `affordhub explore` run (RUN/episodes/episode_*.npz) for the buffer scripts.

An episode file that cannot be read (truncated, not an npz, missing a field) is skipped with a one-line message on
stderr naming it; a run with no readable episode is a one-line error.
"""

import glob
import json
import sys
import zipfile

import numpy as np


def read_episodes(run: str, first: int | None = None):
    """Yield (metadata dict, object_positions (T+2, objects, 3)) for the run's first `first` episodes (all: None)."""
    paths = sorted(glob.glob(f"{run}/episodes/episode_*.npz"))[:first]
    read = 0
    for path in paths:
        try:
            with np.load(path, allow_pickle=False) as episode:
                metadata = json.loads(str(episode["metadata"]))
                positions = np.asarray(episode["object_positions"], dtype=float)
            if positions.ndim != 3 or positions.shape[1] != len(metadata["objects"]):
                raise ValueError(f"object_positions of shape {positions.shape} for {len(metadata['objects'])} objects")
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as error:
            print(f"skipped {path}: {type(error).__name__}: {error}", file=sys.stderr)
            continue
        read += 1
        yield metadata, positions
    if not read:
        raise SystemExit(f"{run}: no readable episodes/episode_*.npz (a run of `affordhub explore`?)")
