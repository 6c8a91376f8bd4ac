"""Session 15: what a goal sampler's goals show on the exploration scenes, read back from the images as the
exploration's waypoint rule reads them (`goal_push`, `stack_base`): no readable move, a move on the table, or a
stack (the object put on another). No exploration is run: the scenes, first frames and per-episode goal
generators are the explore loop's own for `--seed SEED`, episodes 0..N-1.

    python goal_kinds.py MODEL|oracle N [SEED] [OUT.json]
"""

import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from affordhub.exploration.rollout import episode_rng, goal_generator
from affordhub.exploration.waypoints import goal_push, stack_base
from affordhub.exploration.world import ExplorationWorld, draw_oracle_goal, draw_scene
from affordhub.utils.images import to_float, to_uint8


def first_frames_and_goals(source: str, n: int, seed: int) -> tuple[np.ndarray, list[np.ndarray], Counter]:
    """The first frames of `affordhub explore --seed SEED`'s episodes 0..n-1, one goal image for each from `source`
    (a goal model folder, or "oracle"), and the oracle goals' behaviours (empty for a model)."""
    world = ExplorationWorld(64)
    firsts, goals, oracle_kinds = [], [], Counter()
    scenes = [draw_scene(episode_rng(seed, i, 0)) for i in range(n)]
    for i, scene in enumerate(scenes):
        firsts.append(world.reset(scene))
        if source == "oracle":
            goal = draw_oracle_goal(episode_rng(seed, i, 1), scene)
            oracle_kinds[goal.behaviour] += 1
            goals.append(world.render_configuration(goal.positions, goal.yaws))
    world.close()
    firsts = np.stack(firsts)
    if source != "oracle":
        import torch

        from affordhub.goals import load_goal_sampler

        sampler = load_goal_sampler(source)
        with torch.no_grad():
            sampled = sampler.sample_goals(
                to_float(firsts), num_samples=1, generator=[goal_generator(seed, i) for i in range(n)]
            )
        goals = list(to_uint8(sampled[:, 0]))
    return firsts, goals, oracle_kinds


if __name__ == "__main__":
    source, n = sys.argv[1], int(sys.argv[2])
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 0
    firsts, goals, oracle_kinds = first_frames_and_goals(source, n, seed)
    kinds = Counter()
    for first, goal in zip(firsts, goals):
        push = goal_push(first, goal)
        kinds["no readable move" if push is None else "stack" if stack_base(first, push) is not None else "move"] += 1
    result = {
        "source": source,
        "episodes": n,
        "seed": seed,
        "kinds": dict(kinds),
        "oracle_behaviours": dict(oracle_kinds),
    }
    print(json.dumps(result))
    if len(sys.argv) > 4:
        Path(sys.argv[4]).write_text(json.dumps(result, indent=1) + "\n")
