"""Session 19: how an exploration buffer's episodes actually moved the cubes, from the true object positions stored
with each episode (`RUN/episodes/episode_*.npz`, `object_positions`).

Per run: the share of episodes in which the red cube moved more than 10 and 15 cm (start to end, table plane), the
share in which no object, one, or two or more moved more than 2 cm, and,
for each of the four on-table Table II test goals (push 0/1, pick and place 0/1: the red cube from a start to a goal),
the episodes in which a cube started within R of the test start and ended within R of the test goal (red cube / any
cube).

    python buffer_moves.py R RUN... [--first N]   (--first: only each run's first N episodes)
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from affordhub.sim.tasks import PickPlaceTask, PushTask

sys.path.insert(0, str(Path(__file__).resolve().parent))
from buffer_episodes import read_episodes  # noqa: E402

TESTS = {
    f"{task.name}/{i}": (np.array(starts[0]), np.array(goal[:2]))
    for task in (PushTask, PickPlaceTask)
    for i, (starts, goal) in enumerate(zip(task.test_starts, task.test_goals))
}

parser = argparse.ArgumentParser()
parser.add_argument("radius", type=float)
parser.add_argument("runs", nargs="+")
parser.add_argument("--first", type=int, default=None)
args = parser.parse_args()
for run in args.runs:
    counts = {name: [0, 0] for name in TESTS}
    red_moves, objects_moved = [], []
    episodes = 0
    for metadata, positions in read_episodes(run, args.first):
        episodes += 1
        objects = metadata["objects"]
        objects_moved.append(int((np.linalg.norm(positions[-1, :, :2] - positions[0, :, :2], axis=1) > 0.02).sum()))
        for i, obj in enumerate(objects):
            if obj["shape"] != "cube":
                continue
            start, end = positions[0, i, :2], positions[-1, i, :2]
            if obj["name"] == "red_cube":
                red_moves.append(float(np.linalg.norm(end - start)))
            for name, (test_start, test_goal) in TESTS.items():
                if np.linalg.norm(start - test_start) < args.radius and np.linalg.norm(end - test_goal) < args.radius:
                    counts[name][0] += obj["name"] == "red_cube"
                    counts[name][1] += 1
    red_moves = np.array(red_moves)
    result = {
        "run": run,
        "episodes": episodes,
        "red_cube_moved_over_10cm": round(float((red_moves > 0.10).mean()), 3),
        "red_cube_moved_over_15cm": round(float((red_moves > 0.15).mean()), 3),
        "objects_moved_over_2cm_share_0_1_2plus": [
            round(float(np.mean([m == 0 for m in objects_moved])), 3),
            round(float(np.mean([m == 1 for m in objects_moved])), 3),
            round(float(np.mean([m >= 2 for m in objects_moved])), 3),
        ],
        "test_like_red_any": counts,
        "test_like_any_total": sum(c[1] for c in counts.values()),
    }
    print(json.dumps(result))
