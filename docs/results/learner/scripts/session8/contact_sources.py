"""Session 8: which chunks of an exploration buffer moved something: random-waypoint chunks (the policy's chunk
replaced by one held target, no noise: its actions' positions are identical) or the policy's own (noisy) chunks.
Counts actions during which some object moved more than THRESHOLD (m), by the kind of chunk they belong to
(chunks are planned every CHUNK steps from step 0).

    python contact_sources.py RUN [CHUNK] [THRESHOLD]     -> prints JSON
"""

import json
import sys
from pathlib import Path

import numpy as np

from affordhub.exploration.buffer import EpisodeRecord


def main(run: str, chunk: int = 4, threshold: float = 0.005) -> None:
    counts = {"random_waypoint": [0, 0], "policy": [0, 0]}  # [actions, actions that moved an object]
    for path in sorted((Path(run) / "episodes").glob("episode_*.npz")):
        episode = EpisodeRecord.load(path)
        positions = episode.object_positions.astype(np.float64)
        step_moved = (np.linalg.norm(positions[1:-1] - positions[:-2], axis=-1) > threshold).any(1)
        for start in range(0, len(episode.actions), chunk):
            xyz = episode.actions[start : start + chunk, :3]
            kind = "random_waypoint" if len(xyz) > 1 and (xyz == xyz[0]).all() else "policy"
            counts[kind][0] += len(xyz)
            counts[kind][1] += int(step_moved[start : start + chunk].sum())
    print(json.dumps({"run": run, "chunk": chunk, "threshold_m": threshold,
                      **{k: {"actions": a, "moved_an_object": m} for k, (a, m) in counts.items()}}))  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1], *(int(sys.argv[2]),) if len(sys.argv) > 2 else (), *(float(a) for a in sys.argv[3:]))
