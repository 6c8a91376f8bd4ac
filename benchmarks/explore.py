"""Exploration throughput: env steps/s of the full exploration loop against the bare environment.

The bare baseline steps the same exploration scene (`affordhub.exploration.world`: red and blue cubes plus an
extra object, position-mode actions, the retreat at the end of each episode) and nothing else, twice over: with
uniform random actions in other scenes, and replaying the loop's own episodes (same scenes, the actions the loop
executed). Random actions rarely touch an object; the loop's pushes and grasps do, and contacts make the physics
dearer, so the second baseline is the bare cost of the same simulation and the ratio to it is what the loop's
goal sampling, encoding and policy add. The loop is `RolloutContext.run`, which adds per round the goals of its
episodes from the affordance model's prior (one batched call, `RolloutContext.round_goals`) and per step the VQ
encoding of the frame and the policy head. With 1 worker all three run in this process; with 2 workers in a
spawned pool of 2 that returns their frames to this process (the loop through `explore`'s own pool: a worker
samples the round's goals, then the episodes are handed out, the round's weights file and episode pickling
included; the next round's goals, which `explore` queues behind the episodes, are waited for inside the chunk).
Worker start-up and simulator builds are excluded by a warm-up; then random, loop and replay chunks of one round
each alternate `--repeats` times, so all share whatever else the machine is doing. Ratio = loop steps/s / bare
steps/s with the same number of processes. Target: >= 0.7 of the bare environment (both ratios are printed; the
one to replayed actions compares the same contacts).

    MUJOCO_GL=egl OMP_NUM_THREADS=1 python benchmarks/explore.py --model RUN2/policy [--episodes 12] [--steps 15] [--repeats 3]

Without `--model` a randomly initialised `small`-preset policy is used (same cost as a trained one). The loop's
policy is the paper's head by default; `--head spatial --random-waypoint-prob 0.3 --steps 25` measures the spatial
learner (`--learner spatial`, the default of `affordhub explore`: one primitive planned from the heatmaps, then its
waypoints), `--head keypoint_state --action-chunk 4 --random-waypoint-prob 0.5 --waypoint-targets goal` the written
push rule's ablation.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np


def _bare_world():
    from affordhub.exploration.world import ExplorationWorld

    return ExplorationWorld(64)


_world = None


def _init_bare_worker() -> None:
    global _world
    import torch

    torch.set_num_threads(1)
    _world = _bare_world()


RANDOM_SCENES_SEED = 100  # the random-action baseline's scenes (the replay uses the loop's own)


def bare_episode(index: int, steps: int, world=None, replay: tuple[int, np.ndarray] | None = None) -> np.ndarray:
    """One exploration-scene episode and the retreat; its frames (what the loop's workers send back too).

    Uniform random position actions for `steps` steps in scene `index` of `RANDOM_SCENES_SEED`, or with
    `replay=(seed, actions)` the loop's episode `index` of run seed `seed`: its scene and executed actions."""
    from affordhub.exploration.rollout import episode_rng
    from affordhub.exploration.world import draw_scene

    world = world or _world
    if replay is None:
        seed, actions = RANDOM_SCENES_SEED, np.random.default_rng(index).uniform(-1, 1, (steps, 4))
    else:
        seed, actions = replay
    frames = [world.reset(draw_scene(episode_rng(seed, index, 0)))]
    for action in actions:
        frames.append(world.step(action))
    frames.append(world.finish())
    return np.stack(frames)


def cpu_seconds(pids: list[int]) -> float:
    """CPU time (user + system) used so far by this process and the processes `pids` (Linux `/proc`)."""
    total = time.process_time()
    for pid in pids:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime
    return total


def _pid_after(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def wait_until_started(pool, workers: int) -> None:
    """Return once each of the pool's `workers` processes has started and run a task, so that no worker's
    start-up (imports, models, simulators) falls into a timed chunk."""
    seen: set[int] = set()
    while len(seen) < workers:
        seen |= {future.result() for future in [pool.submit(_pid_after, 0.2) for _ in range(workers)]}


def pool_pids(pool) -> list[int]:
    """The worker processes of a process pool (none for work done in this process)."""
    return [] if pool is None else list(pool._processes)


class BareRunner:
    """The bare scene in this process (1 worker) or in a spawned pool (2 workers), driven like the loop's."""

    def __init__(self, workers: int, steps: int):
        from affordhub.utils.pool import spawn_pool, start_all_workers

        self.steps = steps
        self.pool = spawn_pool(workers, initializer=_init_bare_worker) if workers > 1 else None
        if self.pool is not None:
            start_all_workers(self.pool, workers)
        self.world = None if self.pool else _bare_world()

    @property
    def pids(self) -> list[int]:
        return pool_pids(self.pool)

    def run(self, indices: list[int], replays: dict[int, tuple[int, np.ndarray]] | None = None) -> int:
        """Run episodes `indices` (random actions, or the `replays` of `bare_episode`); the steps taken."""
        replays = replays or {}
        if self.pool is None:
            frames = [bare_episode(index, self.steps, self.world, replays.get(index)) for index in indices]
        else:
            futures = [self.pool.submit(bare_episode, i, self.steps, None, replays.get(i)) for i in indices]
            frames = [future.result() for future in futures]
        return sum(len(episode) - 2 for episode in frames)  # first and final frame are no step

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()
        else:
            self.world.close()


class LoopRunner:
    """`RolloutContext.run` (goal sampling, VQ encoding and the head every step) through `explore`'s workers."""

    def __init__(self, config, workers: int):
        import torch

        from affordhub.exploration.learner import use_action_head
        from affordhub.exploration.loop import _Explorers
        from affordhub.policies.affordance import AffordancePolicy

        self.explorers = _Explorers(config, workers)
        policy = AffordancePolicy.from_pretrained(config.encoder)
        use_action_head(policy, config.head, config.action_chunk, config.action_ensemble)
        self.head = {k: v.clone() for k, v in torch.nn.Module.state_dict(policy.action_head).items()}

    @property
    def pool(self):
        return self.explorers.pool

    @property
    def pids(self) -> list[int]:
        return pool_pids(self.explorers.pool)

    def run(self, indices: list[int]) -> dict[int, tuple[int, np.ndarray]]:
        """Explore episodes `indices`; what `BareRunner.run` needs to replay them."""
        episodes = list(self.explorers.run(indices, self.head, None))
        for queued in list(self.explorers.goal_futures.values()):  # the next round's goals count as this chunk's
            queued.result()
        return {episode.index: (self.explorers.config.seed, episode.actions) for episode in episodes}

    def close(self) -> None:
        self.explorers.close()


def compare(config, workers: int, repeats: int) -> dict[str, tuple[float, float]]:
    """Steps/s and CPU seconds per step of the bare scene (random actions; the loop's episodes replayed) and of the
    loop with `workers` processes, timed in alternating chunks: {"random": (steps/s, CPU s/step), "replay": (...),
    "loop": (...)}.

    The runners are built and warmed up first on round 0, until every worker has started (start-up and simulator
    builds excluded); then for rounds 1..`repeats`: a chunk of the round's episodes with random actions, then the
    same episodes through the loop, which samples their goals in one batch (with workers: the round's goals were
    queued behind the previous round's episodes, and this chunk waits for the next round's, so each chunk holds one
    round's goal sampling, as in `explore`'s steady state), then the loop's episodes replayed in the bare scene.
    Alternating makes the three share whatever else the machine is doing, so the ratios stay meaningful on a loaded
    machine. The CPU time (this process and the runner's workers) does not depend on the load much at all: its
    ratio says what the loop adds per step.
    """
    bare, loop = BareRunner(workers, config.episode_steps), LoopRunner(config, workers)
    try:
        warm_up = list(config.round_episodes(0))
        bare.run(warm_up)
        bare.run(warm_up, loop.run(warm_up))
        for runner in (bare, loop):
            if runner.pool is not None:
                wait_until_started(runner.pool, workers)
        elapsed = dict.fromkeys(("random", "replay", "loop"), 0.0)
        cpu, steps = dict(elapsed), dict.fromkeys(elapsed, 0)

        def timed(name: str, runner, *args):
            started, cpu_started = time.perf_counter(), cpu_seconds(runner.pids)
            result = runner.run(*args)
            elapsed[name] += time.perf_counter() - started
            cpu[name] += cpu_seconds(runner.pids) - cpu_started
            return result

        for round_index in range(1, repeats + 1):
            indices = list(config.round_episodes(round_index))
            steps["random"] += timed("random", bare, indices)
            replays = timed("loop", loop, indices)
            steps["loop"] += sum(len(actions) for _, actions in replays.values())
            steps["replay"] += timed("replay", bare, indices, replays)
    finally:
        bare.close()
        loop.close()
    return {name: (steps[name] / elapsed[name], cpu[name] / steps[name]) for name in elapsed}


def main() -> None:
    from affordhub.exploration.waypoints import WAYPOINT_TARGETS
    from affordhub.policies.affordance.configuration_affordance import ACTION_HEAD_TYPES

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", help="affordance policy folder (default: a random small-preset one)")
    parser.add_argument("--episodes", type=int, default=12, help="episodes per chunk (one exploration round)")
    parser.add_argument("--steps", type=int, default=15)
    parser.add_argument("--repeats", type=int, default=3, help="alternating bare / loop chunks of --episodes each")
    parser.add_argument("--head", default="mlp", choices=ACTION_HEAD_TYPES, help="the loop policy's action head")
    parser.add_argument("--action-chunk", type=int, default=1, help="as affordhub explore --action-chunk")
    parser.add_argument("--random-waypoint-prob", type=float, default=0.0, help="as affordhub explore")
    parser.add_argument("--waypoint-targets", default="uniform", choices=WAYPOINT_TARGETS, help="as affordhub explore")
    args = parser.parse_args()

    import torch

    from affordhub.errors import AffordhubError
    from affordhub.exploration.rollout import ExploreConfig
    from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy

    torch.set_num_threads(1)
    model = args.model
    if model is None:
        model = str(Path(tempfile.mkdtemp()) / "policy")
        torch.manual_seed(0)
        AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="prior")).save_pretrained(model)
    try:
        config = ExploreConfig(  # the warm-up round, one round per chunk, and one whose goals the last chunk queues
            method="ours",
            encoder=model,
            goal_model=model,
            episodes=(args.repeats + 2) * args.episodes,
            episodes_per_round=args.episodes,
            episode_steps=args.steps,
            head=args.head,
            action_chunk=args.action_chunk,
            random_waypoint_prob=args.random_waypoint_prob,
            waypoint_targets=args.waypoint_targets,
        )
        AffordancePolicy.from_pretrained(model)  # a bad --model fails here, in one line, not inside a worker
    except (ValueError, AffordhubError) as error:  # each names the bad option or folder
        parser.error(str(error))
    load_before = os.getloadavg()[0]
    print(
        f"loop policy: head {config.head}, action chunk {config.action_chunk}, random-waypoint probability "
        f"{config.random_waypoint_prob}, waypoint targets {config.waypoint_targets}"
    )
    rates = {workers: compare(config, workers, args.repeats) for workers in (1, 2)}
    print(f"load average before / after: {load_before:.1f} / {os.getloadavg()[0]:.1f} (on {os.cpu_count()} cores)")
    print("bare env: random actions in other scenes, and the loop's episodes replayed (its scenes and actions)")
    header = ("bare, random", "bare, replay", "exploration", "ratio to random", "ratio to replay")
    print(f"{'':24s}" + "".join(f"{column:>16s}" for column in header))
    for workers, measured in rates.items():
        name = f"{workers} worker{'s' if workers > 1 else ' '}"
        (random, random_cpu), (replay, replay_cpu), (loop, loop_cpu) = (
            measured[k] for k in ("random", "replay", "loop")
        )
        rows = {
            "steps/s": (random, replay, loop, loop / random, loop / replay),
            "CPU ms/step": (
                random_cpu * 1e3,
                replay_cpu * 1e3,
                loop_cpu * 1e3,
                random_cpu / loop_cpu,
                replay_cpu / loop_cpu,
            ),
        }
        for unit, values in rows.items():
            print(
                f"{f'{name} ({unit})':24s}"
                + "".join(f"{v:16.1f}" for v in values[:3])
                + "".join(f"{v:16.2f}" for v in values[3:])
            )
    print("target: ratio (of steps/s) >= 0.7")


if __name__ == "__main__":
    main()
