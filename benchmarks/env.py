"""Environment speed: env.step at 64×64 against the raw MuJoCo work it wraps, and episodes/s with 1 and 2 workers.

1. Overhead ratio. The env runs `--steps` random actions on PandaPush-v0 (IK + 50 ramped substeps + one
   64×64 overhead render + observation/success bookkeeping). The baseline replays the same servo targets on
   a copy of the same model and data directly in MuJoCo: per control step, set ctrl once, `mj_step` × 50 and
   one 64×64 render. Both run in this process, alternating step by step; medians per step of process CPU
   time and of wall-clock time. Target: <= 1.3x.
2. Scripted-expert episodes/s on the push/pick_place/stack test goals with 1 and 2 worker processes
   (spawned, env created once per worker, a warm-up episode each before timing).
3. Optional (`--simdata-episodes N`): simdata episodes/s, first the simulation alone in this process, then
   `affordhub.sim.simdata.generate` through the shared writer (LeRobot writing, AV1 encoding, worker start-up
   and the final aggregation included) with 1 and 2 workers.

    MUJOCO_GL=egl python benchmarks/env.py [--steps 300] [--episodes 24] [--simdata-episodes 0]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np


def time_env_and_raw(steps: int, rounds: int) -> dict[str, float]:
    """Median seconds per step, wall-clock and process CPU time, for the env and the raw MuJoCo replay.

    The two are timed step by step in alternation (env step i, then raw step i), so load from other processes
    hits both alike. Process CPU time (which includes the renderer's llvmpipe threads) is not inflated by
    time spent waiting for a core, so its ratio is the one to trust on a busy machine.
    """
    import gymnasium as gym

    import affordhub.sim  # noqa: F401  (registers the envs)
    from affordhub.sim.rendering import make_renderer, mujoco
    from affordhub.sim.scene import SUBSTEPS

    env = gym.make("affordhub/PandaPush-v0", goal_index=0, image_size=64)
    unwrapped = env.unwrapped
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 4)).astype(np.float32)
    times: dict[str, list[float]] = {"env wall": [], "raw wall": [], "env cpu": [], "raw cpu": []}
    for _ in range(rounds):
        env.reset(seed=0)
        sim = unwrapped.sim
        model, data = sim.model, mujoco.MjData(sim.model)
        mujoco.mj_copyData(data, model, sim.data)
        renderer = make_renderer(model, 64, 64)
        renderer.update_scene(data, camera="overhead")
        renderer.render()  # the env's renderer is warm too
        for action in actions:
            began, began_cpu = time.perf_counter(), time.process_time()
            env.step(action)
            middle, middle_cpu = time.perf_counter(), time.process_time()
            data.ctrl[:] = sim.data.ctrl
            for _ in range(SUBSTEPS):
                mujoco.mj_step(model, data)
            renderer.update_scene(data, camera="overhead")
            renderer.render()
            ended, ended_cpu = time.perf_counter(), time.process_time()
            times["env wall"].append(middle - began)
            times["raw wall"].append(ended - middle)
            times["env cpu"].append(middle_cpu - began_cpu)
            times["raw cpu"].append(ended_cpu - middle_cpu)
        renderer.close()
    env.close()
    return {key: float(np.median(values)) for key, values in times.items()}


_worker_envs: dict = {}


def _run_expert_episode(job: tuple[str, int, int]) -> bool:
    import gymnasium as gym

    import affordhub.sim  # noqa: F401  (registers the envs)
    from affordhub.sim import env_id
    from affordhub.sim.experts import make_expert

    task, goal_index, seed = job
    key = (task, goal_index)
    if key not in _worker_envs:
        env = gym.make(env_id(task), goal_index=goal_index)
        _worker_envs[key] = (env, make_expert(env))
    env, expert = _worker_envs[key]
    env.reset(seed=seed)
    expert.reset()
    while True:
        _, _, terminated, truncated, info = env.step(expert.act())
        if terminated or truncated:
            return bool(info["is_success"])


def episodes_per_second(workers: int, episodes: int) -> tuple[float, float]:
    """(episodes/s, success rate) of scripted-expert episodes across the tasks' test goals."""
    from affordhub.sim import TASK_NAMES

    jobs = [(task, seed % 2, seed) for seed in range(episodes // len(TASK_NAMES)) for task in TASK_NAMES]
    warmup = [(task, g, 10_000 + w) for w in range(workers) for task in TASK_NAMES for g in (0, 1)]
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        pool.map(_run_expert_episode, warmup, chunksize=len(TASK_NAMES) * 2)
        began = time.perf_counter()
        successes = pool.map(_run_expert_episode, jobs, chunksize=1)
        elapsed = time.perf_counter() - began
    return len(jobs) / elapsed, float(np.mean(successes))


def simulated_episodes_per_second(episodes: int) -> tuple[float, float, float]:
    """(episodes/s wall-clock, episodes per CPU-second, mean frames) of `simulate_episode` alone in this process."""
    from affordhub.sim.simdata import simulate_episode

    simulate_episode(0, 10_000)  # warm-up
    began, began_cpu = time.perf_counter(), time.process_time()
    lengths = [len(simulate_episode(0, index).frames) for index in range(episodes)]
    wall, cpu = time.perf_counter() - began, time.process_time() - began_cpu
    return episodes / wall, episodes / cpu, float(np.mean(lengths))


def simdata_episodes_per_second(workers: int, episodes: int) -> float:
    """Episodes/s of `affordhub.sim.simdata.generate` (simulation + LeRobot writing) with `workers`."""
    from dataset_builders.sim import generate

    with tempfile.TemporaryDirectory() as tmp:
        began = time.perf_counter()
        report = generate(os.path.join(tmp, "sim"), episodes=episodes, seed=0, workers=workers, progress=False)
        elapsed = time.perf_counter() - began
    return report.episodes_written / elapsed


def main() -> None:
    """Run the measurements and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="control steps per timing round (default: 300)")
    parser.add_argument("--rounds", type=int, default=3, help="timing rounds from a fresh reset (default: 3)")
    parser.add_argument("--episodes", type=int, default=24, help="expert episodes per worker setting (default: 24)")
    parser.add_argument("--simdata-episodes", type=int, default=0, help="also time simdata generation (default: off)")
    args = parser.parse_args()

    step = time_env_and_raw(args.steps, args.rounds)
    for clock in ("cpu", "wall"):
        env_step, raw_step = step[f"env {clock}"], step[f"raw {clock}"]
        print(
            f"[{clock:4s}] env.step (64x64, IK + 50 substeps + render): {1 / env_step:7.1f} steps/s ({env_step * 1e3:.2f} ms)"
        )
        print(
            f"[{clock:4s}] raw MuJoCo (50 x mj_step + one 64x64 render): {1 / raw_step:7.1f} steps/s ({raw_step * 1e3:.2f} ms)"
        )
        print(f"[{clock:4s}] overhead ratio env / raw: {env_step / raw_step:.3f}x (target <= 1.3x)")
    for workers in (1, 2):
        rate, success = episodes_per_second(workers, args.episodes)
        print(f"expert episodes/s with {workers} worker(s): {rate:.2f} (success {success:.0%})")
    if args.simdata_episodes:
        rate, cpu_rate, frames = simulated_episodes_per_second(args.simdata_episodes)
        print(
            f"simdata simulation + rendering only, 1 process: {rate:.2f} episodes/s wall-clock, "
            f"{cpu_rate:.2f} episodes per CPU-second ({frames:.1f} frames/episode)"
        )
        for workers in (1, 2):
            rate = simdata_episodes_per_second(workers, args.simdata_episodes)
            print(
                f"simdata episodes/s with {workers} worker(s) ({args.simdata_episodes} episodes, incl. writing): "
                f"{rate:.2f}"
            )
    print(
        f"cpus: {os.cpu_count()}, MUJOCO_GL={os.environ.get('MUJOCO_GL')}, load average: "
        f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}"
    )


if __name__ == "__main__":
    main()
