"""Exploration throughput: env steps/s of the full exploration loop against the bare environment.

The bare baseline steps the same exploration scene (`affordhub.exploration.world`: red and blue cubes plus an
extra object, position-mode actions, the retreat at the end of each episode) with uniform random actions and
nothing else. The loop is `RolloutContext.run`, which adds per episode a goal from the affordance model's prior
(one sample) and per step the VQ encoding of the frame and the policy head; it is timed in this process
(1 worker) and through `explore`'s spawned worker pool (2 workers, per-round head broadcast and episode
pickling included; worker start-up excluded by a warm-up round). Ratio = loop steps/s / bare steps/s with the
same number of processes. Target: >= 0.7.

    MUJOCO_GL=egl OMP_NUM_THREADS=1 python benchmarks/explore.py --model RUN2/policy [--episodes 12] [--steps 15]

Without `--model` a randomly initialised `small`-preset policy is used (same cost as a trained one).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np


def bare_steps_per_second(episodes: int, steps: int, seed: int = 100) -> float:
    """Uniform random position-mode actions in the exploration scene, retreat included; env steps / s."""
    from affordhub.exploration.rollout import episode_rng
    from affordhub.exploration.world import ExplorationWorld, draw_scene

    world = ExplorationWorld(64)
    rng = np.random.default_rng(0)
    world.reset(draw_scene(episode_rng(seed, 0, 0)))  # warm-up: simulators and renderers built
    started = time.perf_counter()
    for index in range(episodes):
        world.reset(draw_scene(episode_rng(seed, index, 0)))
        for _ in range(steps):
            world.step(rng.uniform(-1, 1, 4))
        world.finish()
    elapsed = time.perf_counter() - started
    world.close()
    return episodes * steps / elapsed


def _bare_in_worker(args) -> float:
    import torch

    torch.set_num_threads(1)
    return bare_steps_per_second(*args)


def loop_steps_per_second(config, episodes: int, workers: int) -> float:
    """`RolloutContext.run` over `episodes` episodes with `workers` processes; env steps / s."""
    import torch

    from affordhub.exploration.loop import _Explorers

    explorers = _Explorers(config, workers)
    try:
        head = {k: v.clone() for k, v in torch.nn.Module.state_dict(_head(config)).items()}
        list(explorers.run(list(range(1000, 1000 + workers)), head, None))  # warm-up (start-up, first builds)
        started = time.perf_counter()
        list(explorers.run(list(range(episodes)), head, None))
        elapsed = time.perf_counter() - started
    finally:
        explorers.close()
    return episodes * config.episode_steps / elapsed


def _head(config):
    from affordhub.policies.affordance import AffordancePolicy

    return AffordancePolicy.from_pretrained(config.encoder).action_head


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", help="affordance policy folder (default: a random small-preset one)")
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--steps", type=int, default=15)
    args = parser.parse_args()

    import multiprocessing as mp

    import torch

    from affordhub.exploration.rollout import ExploreConfig
    from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy

    torch.set_num_threads(1)
    model = args.model
    if model is None:
        model = str(Path(tempfile.mkdtemp()) / "policy")
        torch.manual_seed(0)
        AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="prior")).save_pretrained(model)
    config = ExploreConfig(
        method="ours", encoder=model, goal_model=model, episodes=args.episodes, episode_steps=args.steps
    )
    bare_1 = bare_steps_per_second(args.episodes, args.steps)
    loop_1 = loop_steps_per_second(config, args.episodes, workers=1)
    with mp.get_context("spawn").Pool(2) as pool:
        half = max(1, args.episodes // 2)
        pool.map(_bare_in_worker, [(1, args.steps, 300), (1, args.steps, 400)])  # warm-up: worker start-up
        rates = pool.map(_bare_in_worker, [(half, args.steps, 100), (half, args.steps, 200)])
        bare_2 = sum(rates)  # each worker's own timing excludes its simulator build, like the loop's warm-up
    loop_2 = loop_steps_per_second(config, args.episodes, workers=2)
    print(f"load average at the end: {os.getloadavg()[0]:.1f} (on {os.cpu_count()} cores)")
    print(f"{'':24s}{'bare env':>12s}{'exploration':>14s}{'ratio':>8s}")
    for name, bare, loop in (("1 worker  (steps/s)", bare_1, loop_1), ("2 workers (steps/s)", bare_2, loop_2)):
        print(f"{name:24s}{bare:12.1f}{loop:14.1f}{loop / bare:8.2f}")
    print("target: ratio >= 0.7")


if __name__ == "__main__":
    main()
