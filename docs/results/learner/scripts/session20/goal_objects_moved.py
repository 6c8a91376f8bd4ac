"""Session 20: how many objects a goal sampler's goal images show moved, on the exploration scenes (session 15's
goal_kinds.py draws the first frames and goals of `affordhub explore --seed SEED`, episodes 0..N-1).

Both images are read back by colour as the waypoint rule reads them (`find_objects`, 4 px at 64 px): a first-frame
object "moved" when the goal shows its colour but no blob of it within `MIN_GOAL_MOVE_PX` (2 px) of it, "gone"
when the goal shows no blob of its colour. An oracle goal moves one object; a stacked one hides the object under it
(gone), or merges with it when their colours match.

    python goal_objects_moved.py MODEL|oracle N [SEED] [OUT.json]
"""

import json
import math
import sys
from collections import Counter
from pathlib import Path

from affordhub.exploration.waypoints import MIN_GOAL_MOVE_PX
from affordhub.metrics.segmentation import find_objects, rendered_palette

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "session15"))
from goal_kinds import first_frames_and_goals  # noqa: E402


def blobs(image):
    return find_objects(image, rendered_palette(image.shape[0]), 4)


def objects_moved(first, goal) -> tuple[int, int]:
    """(first-frame objects the goal shows elsewhere, first-frame objects whose colour the goal does not show)."""
    after = blobs(goal)
    moved = gone = 0
    for blob in blobs(first):
        distances = [math.dist(blob.centroid, g.centroid) for g in after if g.color == blob.color]
        gone += not distances
        moved += bool(distances) and min(distances) > MIN_GOAL_MOVE_PX
    return moved, gone


source, n = sys.argv[1], int(sys.argv[2])
seed = int(sys.argv[3]) if len(sys.argv) > 3 else 0
firsts, goals, _ = first_frames_and_goals(source, n, seed)
counts = [objects_moved(f, g) for f, g in zip(firsts, goals)]
moved = Counter(m for m, _ in counts)
gone = Counter(g for _, g in counts)
result = {
    "source": source,
    "episodes": n,
    "seed": seed,
    "objects_shown_moved": {str(k): moved[k] for k in sorted(moved)},
    "objects_gone": {str(k): gone[k] for k in sorted(gone)},
    "share_two_or_more_moved": round(sum(v for k, v in moved.items() if k >= 2) / n, 3),
}
print(json.dumps(result))
if len(sys.argv) > 4:
    Path(sys.argv[4]).write_text(json.dumps(result, indent=1) + "\n")
