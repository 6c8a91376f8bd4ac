"""Session 7: how the exploration's interaction rate changes while the policy learns, per block of episodes.

    python interaction_curve.py RUN [BLOCK]        -> prints one line per BLOCK (default 50) episodes, and JSON
"""

import json
import sys
from pathlib import Path

import numpy as np

from affordhub.exploration.buffer import EpisodeRecord
from affordhub.sim.interaction import interaction_stats


def main(run: str, block: int = 50) -> None:
    rows = []
    for path in sorted((Path(run) / "episodes").glob("episode_*.npz")):
        episode = EpisodeRecord.load(path)
        half = [o["half_size"] for o in episode.metadata["objects"]]
        stats = interaction_stats(episode.object_positions.astype(float), half)
        lowest = float(episode.states[:-1, 2].min())
        rows.append((bool(stats.moved_objects), bool(stats.lifted_objects), lowest))
    table = np.array(rows, float)
    curve = []
    for start in range(0, len(table), block):
        part = table[start : start + block]
        curve.append(
            {
                "episodes": f"{start}-{start + len(part) - 1}",
                "moved": float(part[:, 0].mean()),
                "lifted": float(part[:, 1].mean()),
                "mean_lowest_hand_height_cm": 100 * float(part[:, 2].mean()),
            }
        )
        print(json.dumps(curve[-1]))
    (Path(run) / "interaction_curve.json").write_text(json.dumps(curve, indent=1))


if __name__ == "__main__":
    main(sys.argv[1], *(int(a) for a in sys.argv[2:]))
