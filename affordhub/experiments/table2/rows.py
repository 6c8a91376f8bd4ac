"""Table II's row scheduler: each row (method and seed) explores, then its policy is evaluated; one row at a time,
or `rows_at_once` rows side by side in spawned processes, with the same results either way."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

from affordhub.experiments.table2.budgets import Budget
from affordhub.experiments.table2.stages import stage_eval, stage_explore
from affordhub.exploration.options import LearnerOptions
from affordhub.utils.stages import run_stage, timed_stage


def explore_config(method: str, seed: int, encoder: str, goal_models: dict, sizes: Budget, learner: LearnerOptions):
    """The `ExploreConfig` of one row and seed: the budget and learner every method shares, its own goal sampler,
    and the learner's `goal_clearance` for the methods that sample goals from a goal model (0 for the others)."""
    from affordhub.exploration.options import ExplorationSizes
    from affordhub.exploration.rollout import GOAL_MODEL_METHODS, ExploreConfig

    run_sizes = ExplorationSizes(
        episodes=sizes.explore_episodes,
        episode_steps=sizes.episode_steps,
        episodes_per_round=sizes.episodes_per_round,
        updates_per_round=sizes.updates_per_round,
    )
    if method not in GOAL_MODEL_METHODS:
        learner = replace(learner, goal_clearance=0.0)
    return ExploreConfig.of(
        run_sizes, learner, method=method, encoder=encoder, goal_model=goal_models.get(method, ""), seed=seed
    )


def run_rows(
    out: Path, state, configs: dict, sizes: Budget, rows_at_once: int, workers: int, datasets: bool, progress: bool
) -> None:
    """Explore and evaluate every row (`configs`: (method, seed) -> its `ExploreConfig`) that an earlier run has not.

    One row at a time, each with `workers` processes; or K = `rows_at_once` rows at a time in as many spawned
    processes, each row with `workers // K` (at least 1; K shrinks to the rows left). An exploration's rounds
    alternate between stepping the simulator and BC updates in one thread, so with one row at a time a core idles
    during the updates; side by side, rows keep every core busy. Exploration and evaluation give the same results with any number of
    processes, so both ways give the same table. Rows run in parallel show one bar over their stages; the stages'
    own bars are off.
    """
    stages = {}  # stage name -> (title, its ExploreConfig or (method, seed)), in the order of one row at a time
    for (method, seed), config in configs.items():
        key = f"{method}_seed{seed}"
        stages[f"explore_{key}"] = (f"explore {method} (seed {seed}), {sizes.explore_episodes} episodes", config)
        stages[f"eval_{key}"] = (f"evaluate {method} (seed {seed})", (method, seed))
    todo = [name for name in stages if name not in state.stages]
    rows_left = len({name.split("_", 1)[1] for name in todo})
    if rows_at_once == 1 or rows_left <= 1:
        for (method, seed), config in configs.items():
            key = f"{method}_seed{seed}"
            run_stage(
                state,
                f"explore_{key}",
                stages[f"explore_{key}"][0],
                lambda c=config: stage_explore(out, c, sizes, workers, datasets, progress),
            )
            run_stage(
                state,
                f"eval_{key}",
                stages[f"eval_{key}"][0],
                lambda m=method, s=seed: stage_eval(
                    out, state.stages[f"explore_{m}_seed{s}"], m, s, sizes, workers, progress
                ),
            )
        return
    from concurrent.futures import FIRST_COMPLETED, wait

    from tqdm import tqdm

    from affordhub.utils.pool import spawn_pool

    for name in stages:
        if name in state.stages:
            print(f"[{name}] {stages[name][0]}: done in an earlier run, reused")
    slots = min(rows_at_once, rows_left)
    row_workers = max(1, workers // slots)
    print(f"\n{slots} rows at a time, {row_workers} process(es) each")

    def next_task():
        """The next stage to start: an evaluation whose exploration is done first, then the next exploration."""
        ready = [n for n in todo if n.startswith("eval_") and "explore_" + n[len("eval_") :] in state.stages]
        name = (ready or [n for n in todo if n.startswith("explore_")] or [None])[0]
        if name is None:
            return None
        todo.remove(name)
        title, payload = stages[name]
        if name.startswith("explore_"):
            return name, title, stage_explore, (out, payload, sizes, row_workers, datasets, False)
        method, seed = payload
        explored = state.stages[f"explore_{method}_seed{seed}"]
        return name, title, stage_eval, (out, explored, method, seed, sizes, row_workers, False)

    pool = spawn_pool(slots, initializer=_init_row_worker, initargs=(os.getpid(),))
    bar = tqdm(total=len(todo), desc="table2 rows", unit="stage", disable=not progress, dynamic_ncols=True)
    running, failure = {}, None
    try:
        while True:
            while failure is None and len(running) < slots and (task := next_task()) is not None:
                name, title, function, arguments = task
                tqdm.write(f"[{name}] {title}: started")
                running[pool.submit(timed_stage, function, *arguments)] = name
            if not running:
                break
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                name = running.pop(future)
                try:
                    result = future.result()
                except Exception as error:  # the stages in flight still finish and are kept; then it is raised
                    failure = failure or error
                    tqdm.write(f"[{name}] failed: {error}")
                    continue
                state.record(name, result)
                bar.update(1)
                tqdm.write(f"[{name}] finished in {result['seconds']:.0f} s")
    finally:
        bar.close()
        pool.shutdown(cancel_futures=True)
    if failure is not None:
        raise failure


def _init_row_worker(parent_pid: int) -> None:
    import torch

    from affordhub.utils.pool import exit_with_parent

    torch.set_num_threads(1)  # one core per row, as a pool worker of one exploration or evaluation has
    exit_with_parent(parent_pid)  # a row writes its own run folder: never beside the run that resumes it
