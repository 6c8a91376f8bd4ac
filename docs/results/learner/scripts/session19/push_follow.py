"""Session 19: what an exploration buffer's episodes did after their goal-push chunk, from the true object positions.

For each of a run's first N episodes with a goal push (`metadata.goal_push`) whose chunk (the first 4 actions) moved
the pushed object more than 2 cm: whether the rest of the episode (policy chunks, or random-waypoint ones) moved it
more than 1 cm further, and if so whether along the goal's direction (cosine > 0.7) or against it (< -0.3); the
median ratio of its final displacement to its displacement after the chunk; and the run's chunk counts.

    python push_follow.py N RUN...
"""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from buffer_episodes import read_episodes  # noqa: E402

PUSH_CHUNK_FRAMES = 5  # object_positions rows: the start, then one after each action; 4 actions in the chunk

n = int(sys.argv[1])
for run in sys.argv[2:]:
    cosines, ratios, random_chunks, policy_chunks, episodes, cut_short = [], [], 0, 0, 0, 0
    for metadata, positions in read_episodes(run, n):
        episodes += 1
        positions = positions[:, :, :2]
        random_chunks += metadata["random_waypoint_chunks"]
        policy_chunks += sum(1 for _, kind in metadata["chunk_starts"] if kind == "policy")
        push = metadata.get("goal_push")
        if not push:
            continue
        if len(positions) <= PUSH_CHUNK_FRAMES:  # the simulation went unstable during the push chunk (session 20)
            cut_short += 1
            continue
        start, goal = np.array(push["start_xy"]), np.array(push["goal_xy"])
        k = int(np.argmin(np.linalg.norm(positions[0] - start, axis=1)))
        by_chunk = positions[PUSH_CHUNK_FRAMES, k] - positions[0, k]
        if np.linalg.norm(by_chunk) <= 0.02:
            continue
        after = positions[-1, k] - positions[PUSH_CHUNK_FRAMES, k]
        wanted = goal - start
        moved_after = np.linalg.norm(after) > 0.01
        cosines.append(
            float(after @ wanted / (np.linalg.norm(after) * np.linalg.norm(wanted))) if moved_after else np.nan
        )
        ratios.append(float(np.linalg.norm(positions[-1, k] - positions[0, k]) / np.linalg.norm(by_chunk)))
    cosines = np.array(cosines)
    further = cosines[~np.isnan(cosines)]
    result = {
        "run": run,
        "episodes": episodes,
        "pushes_that_moved_it": len(cosines),
        "pushes_cut_short": cut_short,
        "moved_further_after_the_chunk": round(float((~np.isnan(cosines)).mean()), 3),
        "of_those_along_the_goal_direction": round(float((further > 0.7).mean()), 3),
        "of_those_against_it": round(float((further < -0.3).mean()), 3),
        "median_final_over_chunk_displacement": round(float(np.median(ratios)), 2),
        "random_waypoint_chunks": random_chunks,
        "policy_chunks": policy_chunks,
    }
    print(json.dumps(result))
