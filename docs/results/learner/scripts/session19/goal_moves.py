"""Session 19: the moves a goal sampler's goals ask for on the exploration scenes, read back from the images as the
exploration's waypoint rule reads them (`goal_push`): how long, where to, and how often one matches the move of a
Table II test goal. No exploration is run: the scenes, first frames and per-episode goal generators are the explore
loop's own for `--seed SEED`, episodes 0..N-1 (session 15's goal_kinds.py draws them).

A destination is "on another object" within `STACK_RADIUS` (2.5 cm) of another object of the first frame, "next to
another object" within 7 cm (oracle goals on the table keep 7 cm clear). A move "matches" a test goal when its displacement vector (goal minus start, table plane) lies within 5 cm of that
test goal's (the four on-table goals of push and pick and place move the red cube 19-21 cm).

    python goal_moves.py MODEL|oracle N [SEED] [OUT.json]
"""

import json
import sys
from pathlib import Path

import numpy as np

from affordhub.exploration.waypoints import STACK_RADIUS, destination_clearance, goal_push
from affordhub.sim.scene import OBJECT_AREA_HIGH, OBJECT_AREA_LOW
from affordhub.sim.tasks import PickPlaceTask, PushTask

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "session15"))
from goal_kinds import first_frames_and_goals  # noqa: E402

MATCH_RADIUS = 0.05
CLEAR_OF_OTHERS = 0.07  # m: oracle goals on the table keep this far from every other object
TEST_MOVES = np.array(
    [
        np.subtract(goal[:2], starts[0])
        for task in (PushTask, PickPlaceTask)
        for starts, goal in zip(task.test_starts, task.test_goals)
    ]
)


def move_statistics(firsts, goals) -> dict:
    """The moves that `goals` (one image per first frame) ask for, read back as the waypoint rule reads them."""
    pairs = [(f, m) for f, m in ((f, goal_push(f, g)) for f, g in zip(firsts, goals)) if m is not None]
    moves = [m for _, m in pairs]
    clearance = np.array([destination_clearance(f, m) for f, m in pairs])
    vectors = np.array([m.goal_xy - m.start_xy for m in moves])
    lengths = np.linalg.norm(vectors, axis=1)
    destinations = np.array([m.goal_xy for m in moves])
    in_area = ((destinations >= OBJECT_AREA_LOW - 0.02) & (destinations <= OBJECT_AREA_HIGH + 0.02)).all(axis=1)
    to_test = np.linalg.norm(vectors[:, None] - TEST_MOVES[None], axis=2)  # (moves, 4)
    return {
        "readable_moves": len(moves),
        "move_cm_percentiles_10_25_50_75_90": np.round(100 * np.percentile(lengths, [10, 25, 50, 75, 90]), 1).tolist(),
        "share_moves_15cm_or_more": round(float((lengths >= 0.15).mean()), 3),
        "share_destination_in_object_area": round(float(in_area.mean()), 3),
        "share_destination_on_another_object": round(float((clearance < STACK_RADIUS).mean()), 3),
        "share_destination_next_to_another_object": round(
            float(((clearance >= STACK_RADIUS) & (clearance < CLEAR_OF_OTHERS)).mean()), 3
        ),
        "share_matching_a_test_move": round(float((to_test.min(axis=1) < MATCH_RADIUS).mean()), 3),
        "matching_each_test_move": (to_test < MATCH_RADIUS).sum(axis=0).tolist(),
    }


if __name__ == "__main__":
    source, n = sys.argv[1], int(sys.argv[2])
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 0
    firsts, goals, _ = first_frames_and_goals(source, n, seed)
    result = {"source": source, "episodes": n, "seed": seed, **move_statistics(firsts, goals)}
    print(json.dumps(result))
    if len(sys.argv) > 4:
        Path(sys.argv[4]).write_text(json.dumps(result, indent=1) + "\n")
