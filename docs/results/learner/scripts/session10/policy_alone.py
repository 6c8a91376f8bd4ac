"""Session 10: the explored policy alone (no noise, no waypoint chunks) on fresh exploration scenes with oracle
goals: how often it moves an object > 2 cm and brings the oracle's object within 5 cm of its goal position (3-D).

    python policy_alone.py RUN [EPISODES]      -> prints JSON (episodes 100000.. of the run's seed)
"""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file

from affordhub.exploration.rollout import ExploreConfig, RolloutContext

torch.set_num_threads(1)


def main(run: str, episodes: str = "50") -> None:
    saved = json.loads((Path(run) / "run.json").read_text())
    fields = {f.name for f in dataclasses.fields(ExploreConfig)}
    config = ExploreConfig(**{
        **{k: v for k, v in saved.items() if k in fields},
        "method": "oracle", "goal_model": "", "noise_std": 0.0, "random_waypoint_prob": 0.0,
    })  # fmt: skip
    context = RolloutContext(config)
    context.set_weights(load_file(str(Path(run) / "state" / "action_head.safetensors")), None)
    moved = reached = 0
    start_cm, end_cm = [], []
    try:
        for index in range(100000, 100000 + int(episodes)):
            episode = context.run(index)
            p, goal = episode.object_positions, np.asarray(episode.metadata["oracle_goal_positions"])
            moved += bool((np.linalg.norm(p[:, :, :2] - p[0, :, :2], axis=-1).max(0) > 0.02).any())
            i = episode.metadata["goal_sampler"]["object_index"]  # as `exploration_statistics`: 3-D, within 5 cm
            start_cm.append(100 * np.linalg.norm(p[0, i] - goal[i]))
            end_cm.append(100 * np.linalg.norm(p[-1, i] - goal[i]))
            reached += bool(end_cm[-1] < 5)
    finally:
        context.close()
    n = int(episodes)
    print(json.dumps({"run": run, "episodes": n, "moved": moved / n, "oracle_goal_reached": reached / n,
                      "goal_object_to_goal_start_cm": float(np.mean(start_cm)),
                      "goal_object_to_goal_end_cm": float(np.mean(end_cm))}))  # fmt: skip


if __name__ == "__main__":
    main(*sys.argv[1:])
