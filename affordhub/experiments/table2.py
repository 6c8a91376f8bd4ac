"""`affordhub experiment table2`: the paper's Table II in the simulator, from passive data to the table.

Stages (each recorded in OUT/table2_state.json when it completes; `--resume` reuses them and resumes the
interrupted one where its tool can):
1. `data`: simulated passive interactions (scripted pushes, lifts, stacks), the evaluation cubes held out;
2. `affordance`: the affordance model on those pairs (the budget's goal recipe, `affordhub.training.RECIPES`,
   at the budget's data and step counts: 16x16 cell-local codes, a move prior), or `--model`;
3. `cvae`, `pix2pix`: the baseline goal models on the same pairs, or `--cvae` / `--pix2pix`;
4. `goals`: a goal grid per generative method for the evaluation scenes (objects never seen in training);
5. per method and seed, `explore`: exploration + relabelled BC (`affordhub.exploration`), the same encoder,
   head, BC recipe, exploration noise and budget for every method; then `eval`: the final policy on every task's
   test goals, and its snapshots (learning curves) on fewer trials; `--rows-at-once` rows side by side;
6. `references`: the scripted expert and random actions on the same trials;
7. the report: table2.md, table2.json, learning_curves.png, exploration videos.

One goal-conditioned policy per method and seed is trained and evaluated on all three tasks, as in the paper.
Success per task = mean over seeds of the per-seed success rate, with a 95 % interval: Student-t over seeds when
there are several, Wilson over the pooled trials for one seed.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from affordhub.errors import AffordhubError
from affordhub.exploration.evaluation import evaluate_position_mode, record_evaluation_in_card

METHOD_ORDER = ("ours", "cvae", "pix2pix", "curiosity", "oracle", "none")
REFERENCES = ("scripted", "random")
STATE_FILE = "table2_state.json"


class ExperimentError(AffordhubError, ValueError):
    """An experiment request that cannot run (bad options, an output folder in the way)."""


@dataclass(frozen=True)
class Budget:
    """How big every stage of the experiment is."""

    name: str
    seeds: int
    goal_recipe: str  # the affordance model's recipe (`RECIPES`); the budget sets its episodes and steps
    sim_episodes: int
    vqvae_steps: int
    prior_steps: int
    baseline_steps: int
    explore_episodes: int
    episode_steps: int
    episodes_per_round: int
    updates_per_round: int
    eval_episodes_per_goal: int
    curve_points: tuple[int, ...]
    curve_episodes_per_goal: int


BUDGETS = {
    # Sized for about 15 minutes on a quiet 2-core machine with 2 workers (the measured time is in README.md).
    "small": Budget(
        "small",
        seeds=1,
        goal_recipe="small",
        sim_episodes=120,
        vqvae_steps=500,
        prior_steps=100,
        baseline_steps=200,
        explore_episodes=40,
        episode_steps=15,
        episodes_per_round=10,
        updates_per_round=40,
        eval_episodes_per_goal=5,
        curve_points=(20,),
        curve_episodes_per_goal=2,
    ),
    # The test suite's: every stage at toy size.
    "toy": Budget(
        "toy",
        seeds=1,
        goal_recipe="small",
        sim_episodes=4,
        vqvae_steps=4,
        prior_steps=4,
        baseline_steps=4,
        explore_episodes=4,
        episode_steps=3,
        episodes_per_round=2,
        updates_per_round=2,
        eval_episodes_per_goal=1,
        curve_points=(2,),
        curve_episodes_per_goal=1,
    ),
    # The affordance model is exactly the `cpu` recipe; the baselines train on the same 1200 episodes.
    "full": Budget(
        "full",
        seeds=3,
        goal_recipe="cpu",
        sim_episodes=1200,
        vqvae_steps=1500,
        prior_steps=400,
        baseline_steps=1500,
        explore_episodes=300,
        episode_steps=15,
        episodes_per_round=20,
        updates_per_round=60,
        eval_episodes_per_goal=25,
        curve_points=(75, 150, 225),
        curve_episodes_per_goal=5,
    ),
}


def resize_exploration(
    sizes: Budget,
    episodes: int | None = None,
    episodes_per_round: int | None = None,
    updates_per_round: int | None = None,
) -> Budget:
    """`sizes` with its exploration resized (`--episodes`, `--episodes-per-round`, `--updates-per-round`; None keeps
    the budget's). The learning-curve points keep their share of the run, on round boundaries, and the name says
    the budget was resized (it goes into table2.md and the model cards)."""
    if episodes is None and episodes_per_round is None and updates_per_round is None:
        return sizes
    total = sizes.explore_episodes if episodes is None else episodes
    per_round = sizes.episodes_per_round if episodes_per_round is None else episodes_per_round
    updates = sizes.updates_per_round if updates_per_round is None else updates_per_round
    if total < 1 or per_round < 1 or updates < 0:
        raise ExperimentError(
            f"--episodes ({total}) and --episodes-per-round ({per_round}) must be >= 1, --updates-per-round "
            f"({updates}) >= 0"
        )
    points = {per_round * round(point / sizes.explore_episodes * total / per_round) for point in sizes.curve_points}
    return replace(
        sizes,
        name=f"{sizes.name}, exploration resized",
        explore_episodes=total,
        episodes_per_round=per_round,
        updates_per_round=updates,
        curve_points=tuple(sorted(p for p in points if 0 < p < total)),
    )


def _t_quantile_975(dof: int) -> float:
    table = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}
    return table.get(dof, 1.96 if dof > 30 else 2.2)


def seed_interval(rates: list[float], successes: int, trials: int) -> tuple[float, float, float]:
    """(mean, low, high) in percent: mean of per-seed rates, t interval over seeds (Wilson for one seed)."""
    from affordhub.evaluation import wilson_interval

    mean = sum(rates) / len(rates)
    if len(rates) == 1:
        low, high = wilson_interval(successes, trials)
        return mean, 100 * low, 100 * high
    sd = math.sqrt(sum((r - mean) ** 2 for r in rates) / (len(rates) - 1))
    half = _t_quantile_975(len(rates) - 1) * sd / math.sqrt(len(rates))
    return mean, max(0.0, mean - half), min(100.0, mean + half)


def run_table2(
    out: str | Path,
    budget: str = "small",
    seeds: int | None = None,
    workers: int = 2,
    resume: bool = False,
    model: str | None = None,
    cvae: str | None = None,
    pix2pix: str | None = None,
    methods: tuple[str, ...] = METHOD_ORDER,
    episodes: int | None = None,
    episodes_per_round: int | None = None,
    updates_per_round: int | None = None,
    relabel: str = "final",
    head: str = "mlp",
    action_chunk: int = 1,
    action_ensemble: int = 1,
    noise_std: float = 0.5,
    noise_mode: str = "step",
    random_waypoint_prob: float = 0.0,
    waypoint_targets: str = "uniform",
    bc_tuples: str = "all",
    contact_threshold: float = 0.005,
    contact_window: int = 0,
    bc_shift: int = 0,
    goal_clearance: float = 0.0,
    rows_at_once: int | None = None,
    datasets: bool = True,
    progress: bool = True,
    command: str = "",
) -> dict[str, Any]:
    """Run the experiment into `out`; returns the table2.json document.

    `episodes`, `episodes_per_round` and `updates_per_round` resize the budget's exploration (`resize_exploration`).
    `head`, `action_chunk`, `action_ensemble`, the exploration noise (`noise_std`, `noise_mode`, `random_waypoint_prob`,
    `waypoint_targets`) and the BC
    tuples (`bc_tuples`, `contact_threshold`, `contact_window`) and their augmentation (`bc_shift`; see
    `ExploreConfig`) are the same for every method:
    only the goal sampler / explorer differs between rows. `goal_clearance` (`ExploreConfig.goal_clearance`, not the
    paper's) redraws the goals of every goal-model method (ours, CVAE, Pix2Pix) alike; the other methods sample none.
    `rows_at_once` (default: `workers`) rows explore and evaluate at the same time, each with `workers //
    rows_at_once` processes (`_run_rows`); the results do not depend on it. `datasets=False` leaves out each row's
    LeRobot dataset export (`RUN/dataset`), about a quarter of a row's exploration time; the table does not depend
    on it.
    """
    from affordhub.demo import DemoState, run_stage

    if budget not in BUDGETS:
        raise ExperimentError(f"unknown budget {budget!r}; choose one of {', '.join(BUDGETS)}")
    sizes = resize_exploration(BUDGETS[budget], episodes, episodes_per_round, updates_per_round)
    seeds = sizes.seeds if seeds is None else seeds
    rows_at_once = workers if rows_at_once is None else rows_at_once
    unknown = [m for m in methods if m not in METHOD_ORDER]
    if unknown or not methods:
        raise ExperimentError(f"unknown methods {unknown}; choose from {', '.join(METHOD_ORDER)}")
    from affordhub.policies.affordance.configuration_affordance import ACTION_HEAD_TYPES

    if head not in ACTION_HEAD_TYPES:
        raise ExperimentError(f"unknown head {head!r}; choose one of {', '.join(ACTION_HEAD_TYPES)}")
    if seeds < 1 or workers < 1 or rows_at_once < 1:
        raise ExperimentError(
            f"--seeds ({seeds}), --workers ({workers}) and --rows-at-once ({rows_at_once}) must be >= 1"
        )
    policy_options = {
        "head": head,
        "action_chunk": action_chunk,
        "action_ensemble": action_ensemble,
        "noise_std": noise_std,
        "noise_mode": noise_mode,
        "random_waypoint_prob": random_waypoint_prob,
        "waypoint_targets": waypoint_targets,
        "bc_tuples": bc_tuples,
        "contact_threshold": contact_threshold,
        "contact_window": contact_window,
        "bc_shift": bc_shift,
    }
    from affordhub.exploration.rollout import GOAL_MODEL_METHODS, OPTIONS_BEFORE_THEY_EXISTED, ExploreConfig

    try:  # the options' own checks, before anything is written (a goal model's, for goal_clearance)
        ExploreConfig(
            method="ours",
            encoder="",
            goal_model="ours",
            relabel=relabel,
            goal_clearance=goal_clearance,
            **policy_options,
        )
    except ValueError as error:
        raise ExperimentError(str(error)) from None
    if goal_clearance and not set(methods) & set(GOAL_MODEL_METHODS):
        raise ExperimentError(
            f"--goal-clearance redraws goal-model goals ({', '.join(GOAL_MODEL_METHODS)}); "
            f"none of the methods {', '.join(methods)} samples any"
        )
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not resume:
        raise ExperimentError(f"{out} exists; pass --resume to continue that run or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    state = DemoState.load(out, STATE_FILE)
    started = time.perf_counter()
    settings = {
        "budget": asdict(sizes),
        "seeds": seeds,
        "workers": workers,
        "methods": list(methods),
        "relabel": relabel,
        **policy_options,
        "goal_clearance": goal_clearance,
        "model": model,
        "cvae": cvae,
        "pix2pix": pix2pix,
    }
    saved = {  # a run from before one of the options it records ran with that option's old value
        **{k: v for k, v in OPTIONS_BEFORE_THEY_EXISTED.items() if k in settings},
        **{k: v for k, v in state.stages.get("settings", {}).items() if k != "seconds"},
    }
    if "settings" in state.stages and saved != json.loads(json.dumps(settings)):
        raise ExperimentError(f"{out} was started with other settings ({out / STATE_FILE}); use another --out")
    run_stage(state, "settings", "experiment settings", lambda: json.loads(json.dumps(settings)))

    needs_data = model is None or ("cvae" in methods and cvae is None) or ("pix2pix" in methods and pix2pix is None)
    if needs_data:
        run_stage(
            state,
            "data",
            f"simulated passive data: {sizes.sim_episodes} episodes, evaluation cubes held out",
            lambda: _stage_data(out, sizes, workers, progress),
        )
    if model is None:
        run_stage(
            state,
            "affordance",
            f"affordance model ({sizes.goal_recipe} recipe): VQ-VAE {sizes.vqvae_steps} + prior {sizes.prior_steps} steps",
            lambda: _stage_affordance(out, state, sizes, progress),
        )
        model = state.stages["affordance"]["policy_dir"]
    goal_models = {"ours": model}
    for kind, given in (("cvae", cvae), ("pix2pix", pix2pix)):
        if kind not in methods:
            continue
        if given is None:
            run_stage(
                state,
                kind,
                f"{kind} goal model, {sizes.baseline_steps} steps",
                lambda kind=kind: _stage_baseline(out, state, kind, sizes, progress),
            )
            given = state.stages[kind]["model_dir"]
        goal_models[kind] = given
    run_stage(
        state, "goals", "goal grids for the evaluation scenes", lambda: _stage_goal_grids(out, goal_models, methods)
    )

    rows = [(method, seed) for seed in range(seeds) for method in methods]
    configs = {
        (m, s): explore_config(m, s, model, goal_models, sizes, relabel, policy_options, goal_clearance)
        for m, s in rows
    }
    _run_rows(out, state, configs, sizes, rows_at_once, workers, datasets, progress)
    run_stage(
        state,
        "references",
        "scripted expert and random actions on the same test goals",
        lambda: _stage_references(out, sizes, seeds, workers, progress),
    )
    run_stage(state, "videos", "exploration videos", lambda: _stage_videos(out, methods))
    return _report(
        out,
        state,
        sizes,
        seeds,
        methods,
        model,
        goal_models,
        command,
        time.perf_counter() - started,
        relabel,
        policy_options,
        goal_clearance,
    )


# -- stages ------------------------------------------------------------------------------------------------
def _stage_data(out: Path, sizes: Budget, workers: int, progress: bool) -> dict:
    from dataset_builders.sim import generate

    root = out / "data" / "sim"
    report = generate(
        root,
        episodes=sizes.sim_episodes,
        seed=0,
        exclude_eval_objects=True,
        workers=workers,
        progress=progress,
        resume=root.exists(),
        image_format="png",
    )
    return {"root": str(root), "episodes": report.episodes_written, "frames": report.frames_written}


def _stage_affordance(out: Path, state, sizes: Budget, progress: bool) -> dict:
    from affordhub.training import get_recipe, train_recipe

    recipe = replace(
        get_recipe(sizes.goal_recipe),
        sim_episodes=sizes.sim_episodes,
        vqvae_steps=sizes.vqvae_steps,
        prior_steps=sizes.prior_steps,
    )
    runs = out / "runs"  # runs/vqvae then runs/prior; each stage resumes from its checkpoints
    prior = train_recipe(recipe, [state.stages["data"]["root"]], runs, seed=0, resume=True, progress=progress)
    vq = json.loads((runs / "vqvae" / "summary.json").read_text())
    return {"policy_dir": str(prior.policy_dir), "vqvae_metrics": vq["metrics"], "prior_metrics": prior.metrics}


def _stage_baseline(out: Path, state, kind: str, sizes: Budget, progress: bool) -> dict:
    from affordhub.baselines import train_goal_model

    model_dir = train_goal_model(
        kind,
        [state.stages["data"]["root"]],
        out / "runs" / kind,
        steps=sizes.baseline_steps,
        batch_size=16,
        seed=0,
        progress=progress,
    )
    return {"model_dir": str(model_dir)}


def _stage_goal_grids(out: Path, goal_models: dict[str, str], methods) -> dict:
    import torch

    from affordhub.demo import evaluation_scenes
    from affordhub.goals import load_goal_sampler
    from affordhub.utils.images import save_image_grid

    names, scenes = evaluation_scenes(0)
    grids, rows = {}, []
    for method in [m for m in METHOD_ORDER if m in goal_models and m in methods]:
        sampler = load_goal_sampler(goal_models[method])
        goals = sampler.sample_goals(scenes, num_samples=6, generator=torch.Generator().manual_seed(0))
        grid = torch.cat([scenes[:, None], goals], 1)
        grids[method] = str(save_image_grid(_enlarge(grid), out / "goals" / f"goals_{method}.png"))
        rows.append(goals[:, :3])
    if rows:  # Fig. 4 style: scene, then 3 goals of each method side by side
        combined = torch.cat([scenes[:, None], *rows], 1)
        grids["all"] = str(save_image_grid(_enlarge(combined), out / "goals" / "goals_all.png"))
    return {
        "scenes": names,
        "grids": grids,
        "methods_in_all": [m for m in METHOD_ORDER if m in goal_models and m in methods],
    }


def _enlarge(rows):
    import torch

    return torch.nn.functional.interpolate(rows.flatten(0, 1), scale_factor=2, mode="nearest").unflatten(
        0, rows.shape[:2]
    )


def _run_rows(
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
    from affordhub.demo import run_stage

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
                lambda c=config: _stage_explore(out, c, sizes, workers, datasets, progress),
            )
            run_stage(
                state,
                f"eval_{key}",
                stages[f"eval_{key}"][0],
                lambda m=method, s=seed: _stage_eval(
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
            return name, title, _stage_explore, (out, payload, sizes, row_workers, datasets, False)
        method, seed = payload
        explored = state.stages[f"explore_{method}_seed{seed}"]
        return name, title, _stage_eval, (out, explored, method, seed, sizes, row_workers, False)

    pool = spawn_pool(slots, initializer=_init_row_worker, initargs=(os.getpid(),))
    bar = tqdm(total=len(todo), desc="table2 rows", unit="stage", disable=not progress, dynamic_ncols=True)
    running, failure = {}, None
    try:
        while True:
            while failure is None and len(running) < slots and (task := next_task()) is not None:
                name, title, function, arguments = task
                tqdm.write(f"[{name}] {title}: started")
                running[pool.submit(_timed_stage, function, *arguments)] = name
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


def _timed_stage(function, *arguments) -> dict:
    """`function(*arguments)`, with its wall time as "seconds" (as `run_stage` records it)."""
    start = time.perf_counter()
    result = function(*arguments)
    result["seconds"] = round(time.perf_counter() - start, 1)
    return result


def explore_config(
    method: str,
    seed: int,
    encoder: str,
    goal_models: dict,
    sizes: Budget,
    relabel: str,
    policy_options: dict,
    goal_clearance: float,
):
    """The `ExploreConfig` of one row and seed: the budget and options every method shares, its own goal sampler,
    and `goal_clearance` for the methods that sample goals from a goal model (0 for the others)."""
    from affordhub.exploration.rollout import GOAL_MODEL_METHODS, ExploreConfig

    episode_steps = sizes.episode_steps
    if (
        policy_options["head"] == "spatial"
    ):  # primitives: an episode as long as an evaluation episode, primitive batches
        from affordhub.exploration.spatial import SPATIAL_BATCH_SIZE, SPATIAL_EPISODE_STEPS

        episode_steps, policy_options = SPATIAL_EPISODE_STEPS, {"batch_size": SPATIAL_BATCH_SIZE, **policy_options}
    return ExploreConfig(
        method=method,
        encoder=encoder,
        goal_model=goal_models.get(method, ""),
        episodes=sizes.explore_episodes,
        episode_steps=episode_steps,
        episodes_per_round=sizes.episodes_per_round,
        updates_per_round=sizes.updates_per_round,
        relabel=relabel,
        seed=seed,
        goal_clearance=goal_clearance if method in GOAL_MODEL_METHODS else 0.0,
        **policy_options,
    )


def _stage_explore(out: Path, config, sizes: Budget, workers: int, datasets: bool, progress: bool) -> dict:
    """Explore one row (`config`), then export its episodes as a LeRobot dataset unless `datasets` is False."""
    from affordhub.exploration.dataset import export_dataset
    from affordhub.exploration.loop import explore
    from affordhub.exploration.report import exploration_statistics
    from affordhub.policies.affordance import AffordancePolicy

    run = out / "runs" / f"explore_{config.method}_seed{config.seed}"
    result = explore(
        config, run, workers=workers, resume=run.exists(), progress=progress, snapshot_episodes=sizes.curve_points
    )
    report = export_dataset(run, workers=1, progress=False) if datasets else None
    vectors = AffordancePolicy.from_pretrained(config.encoder).vqvae.code_vectors
    return {
        "run": str(run),
        "policy_dir": str(result.policy_dir),
        "dataset": str(run / "dataset") if report else None,
        "dataset_episodes": report.episodes_written if report else 0,
        "history": result.history,
        "snapshots": {str(k): str(v) for k, v in result.snapshots.items()},
        "statistics": exploration_statistics(run, vectors),
    }


def _stage_eval(out: Path, explored: dict, method: str, seed: int, sizes: Budget, workers: int, progress: bool) -> dict:
    """Evaluate the policy of one row's exploration (`explored`: its `_stage_explore` result) and its snapshots."""
    base = out / "eval" / f"{method}_seed{seed}"
    final = evaluate_position_mode(
        explored["policy_dir"],
        base / "final",
        sizes.eval_episodes_per_goal,
        seed,
        workers,
        videos=2 if seed == 0 else 0,
        progress=progress,
        label=method,
    )
    curve = {}
    for count, directory in sorted(explored["snapshots"].items(), key=lambda kv: int(kv[0])):
        if int(count) == sizes.explore_episodes:
            continue
        curve[count] = evaluate_position_mode(
            directory,
            base / f"episodes_{int(count):06d}",
            sizes.curve_episodes_per_goal,
            seed,
            workers,
            videos=0,
            progress=progress,
            label=f"{method}@{count}",
        )
    return {"final": final, "curve": curve}


def _stage_references(out: Path, sizes: Budget, seeds: int, workers: int, progress: bool) -> dict:
    rows = {}
    for policy in REFERENCES:
        rows[policy] = {
            f"seed{seed}": evaluate_position_mode(
                policy,
                out / "eval" / f"{policy}_seed{seed}",
                sizes.eval_episodes_per_goal,
                seed,
                workers,
                videos=1 if seed == 0 else 0,
                progress=progress,
                label=policy,
            )
            for seed in range(seeds)
        }
    return rows


def _stage_videos(out: Path, methods) -> dict:
    """Per method (seed 0): the first two and the last two exploration episodes, observation | goal."""
    from affordhub.evaluation.video import Mp4Writer, compose_frame
    from affordhub.exploration.buffer import EpisodeRecord

    videos = {}
    for method in methods:
        files = sorted((out / "runs" / f"explore_{method}_seed0" / "episodes").glob("episode_*.npz"))
        if not files:
            continue
        chosen = files[:2] + files[-2:] if len(files) > 4 else files
        writer = Mp4Writer(out / "videos" / f"explore_{method}.mp4", fps=4)
        for path in chosen:
            episode = EpisodeRecord.load(path)
            for t, frame in enumerate(episode.frames):
                last = t == len(episode.frames) - 1
                caption = f"{method} episode {episode.index} " + ("final (arm retreated)" if last else f"step {t}")
                writer.add(compose_frame(frame, episode.goal_image, None, caption))
        videos[method] = str(writer.close())
    return {"videos": videos}


# -- report ------------------------------------------------------------------------------------------------
def summarize_over_seeds(evals: list[dict]) -> dict:
    """Per task and overall: mean over seeds with the 95 % interval, from per-seed evaluation summaries
    (`evaluate_position_mode`'s: "tasks" and "overall" entries with successes, episodes and pc_success)."""
    from affordhub.sim import TASK_NAMES

    row = {}
    for task in [*TASK_NAMES, "overall"]:
        cells = [e["overall"] if task == "overall" else e["tasks"][task] for e in evals]
        rates = [c["pc_success"] for c in cells]
        successes, trials = sum(c["successes"] for c in cells), sum(c["episodes"] for c in cells)
        mean, low, high = seed_interval(rates, successes, trials)
        row[task] = {
            "pc_success": mean,
            "ci95": [low, high],
            "successes": successes,
            "episodes": trials,
            "per_seed": rates,
        }
    return row


def mean_statistics(per_seed: list[dict]) -> dict:
    """`exploration_statistics` averaged over seeds, key by key (a key missing from a seed is left out of its mean)."""
    return {
        key: sum(s[key] for s in per_seed if key in s) / max(1, sum(key in s for s in per_seed)) for key in per_seed[0]
    }


REFERENCE_TITLES = {"scripted": "scripted expert (reference)", "random": "random actions (reference)"}


def success_table(rows: dict[str, dict], names) -> list[str]:
    """Table II's markdown lines: one row per name in `names` (a method or reference; `rows[name]` is
    `summarize_over_seeds`'s), success per task and overall as "mean% [95% interval] (successes/trials)"."""
    from affordhub.exploration.report import METHOD_TITLES
    from affordhub.sim import TASK_NAMES

    titles = {**METHOD_TITLES, **REFERENCE_TITLES}
    task_titles = {"push": "Pushing", "pick_place": "Pick and Place", "stack": "Stacking"}
    lines = [
        "| Method | " + " | ".join(task_titles[t] for t in TASK_NAMES) + " | Overall |",
        "|---|" + "---|" * (len(TASK_NAMES) + 1),
    ]
    for name in names:
        cells = [rows[name][t] for t in [*TASK_NAMES, "overall"]]
        lines.append(
            f"| {titles[name]} | "
            + " | ".join(
                f"{c['pc_success']:.0f}% [{c['ci95'][0]:.0f}, {c['ci95'][1]:.0f}] ({c['successes']}/{c['episodes']})"
                for c in cells
            )
            + " |"
        )
    return lines


def exploration_table(stats: dict[str, dict], methods) -> list[str]:
    """The exploration statistics' markdown lines: one row per method (`stats[method]`: `exploration_statistics`,
    averaged over seeds)."""
    from affordhub.exploration.report import METHOD_TITLES

    lines = [
        "| Method | moved > 2 cm | lifted > 3 cm | resting on another | final displacement spread | goal closeness | oracle goal reached |",
        "|---|---|---|---|---|---|---|",
    ]
    for method in methods:
        s = stats[method]
        closeness = f"{s['goal_closeness']:.2f}" if "goal_closeness" in s else "-"
        reached = (
            f"{100 * s['oracle_goal_reached']:.0f}% ({s['oracle_goal_distance_cm']:.1f} cm)"
            if "oracle_goal_reached" in s
            else "-"
        )
        lines.append(
            f"| {METHOD_TITLES[method]} | {100 * s['moved']:.0f}% | {100 * s['lifted']:.0f}% | {100 * s['stacked']:.0f}% "
            f"| {s['final_displacement_spread_cm']:.1f} cm | {closeness} | {reached} |"
        )
    return lines


def _report(
    out: Path,
    state,
    sizes: Budget,
    seeds: int,
    methods,
    model: str,
    goal_models: dict,
    command: str,
    wall_s: float,
    relabel: str,
    policy_options: dict,
    goal_clearance: float,
) -> dict:
    stages = state.stages
    head = policy_options["head"]
    rows, stats, curves = {}, {}, {}
    for method in methods:
        evals = [stages[f"eval_{method}_seed{s}"]["final"] for s in range(seeds)]
        rows[method] = summarize_over_seeds(evals)
        per_seed_stats = [stages[f"explore_{method}_seed{s}"]["statistics"] for s in range(seeds)]
        stats[method] = mean_statistics(per_seed_stats)
        points = {}
        for s in range(seeds):
            for count, entry in stages[f"eval_{method}_seed{s}"]["curve"].items():
                points.setdefault(int(count), []).append(entry["overall"]["pc_success"])
            points.setdefault(sizes.explore_episodes, []).append(
                stages[f"eval_{method}_seed{s}"]["final"]["overall"]["pc_success"]
            )
        curves[method] = {count: sum(v) / len(v) for count, v in sorted(points.items())}
    for reference in REFERENCES:
        rows[reference] = summarize_over_seeds([stages["references"][reference][f"seed{s}"] for s in range(seeds)])
    curve_png = _plot_curves(curves, out / "learning_curves.png", sizes)
    datasets = {f"{m}_seed{s}": stages[f"explore_{m}_seed{s}"].get("dataset") for m in methods for s in range(seeds)}
    total_s = sum(v.get("seconds", 0.0) for v in stages.values() if isinstance(v, dict))
    document = {
        "command": command,
        "budget": asdict(sizes),
        "seeds": seeds,
        "relabel": relabel,
        **policy_options,
        "goal_clearance": goal_clearance,
        "goal_models": goal_models,
        "encoder": model,
        "rows": rows,
        "exploration_statistics": stats,
        "learning_curves": {m: {str(k): v for k, v in c.items()} for m, c in curves.items()},
        "goal_grids": stages["goals"]["grids"],
        "videos": stages["videos"]["videos"],
        "datasets": datasets,
        "stage_seconds": {k: v.get("seconds") for k, v in stages.items() if isinstance(v, dict)},
        "total_stage_seconds": round(total_s, 1),
    }
    (out / "table2.json").write_text(json.dumps(document, indent=2))
    lines = [
        "# Table II in simulation",
        "",
        f"Budget `{sizes.name}`: {sizes.explore_episodes} exploration episodes x {sizes.episode_steps} position-mode "
        f"actions per method and seed, {sizes.updates_per_round} BC updates after every {sizes.episodes_per_round} "
        f"episodes; {seeds} seed(s); evaluation {sizes.eval_episodes_per_goal} trials per test goal (2 per task); "
        f"action head `{head}`"
        + {"mlp": " (the paper's)", "keypoint": " (pixel keypoints, not the paper's)"}.get(
            head, " (pixel keypoints and the hand's state, not the paper's)"
        )
        + (f" planning {chunk} actions at once" if (chunk := policy_options["action_chunk"]) > 1 else "")
        + (f", an ensemble of {size} heads" if (size := policy_options["action_ensemble"]) > 1 else "")
        + f", hindsight relabelling `{relabel}`{_bc_tuples_description(policy_options)}; exploration noise "
        f"{_noise_description(policy_options)}{_goal_clearance_description(goal_clearance)}. "
        "Success: mean over seeds [95% interval] (successes/trials).",
        "",
        *success_table(rows, [*methods, *REFERENCES]),
        "",
        "## Exploration statistics (true simulator state, all exploration episodes)",
        "",
        *exploration_table(stats, methods),
        "",
        "Goal closeness: mean over episodes of d(final frame, goal) / d(first frame, goal) in the encoder's code-vector "
        "space (< 1: the episode ended closer to its goal than it started). Oracle goal reached: the moved object "
        "ended within 5 cm of its goal position (mean distance in brackets).",
        "",
        f"Learning curves: `{curve_png.name}`. Goal grids: "
        + ", ".join(f"`goals/{Path(p).name}`" for p in stages["goals"]["grids"].values())
        + ". Exploration videos: "
        + ", ".join(f"`videos/{Path(p).name}`" for p in stages["videos"]["videos"].values())
        + ". "
        + _datasets_description(datasets),
        "",
        f"Command: `{command}`" if command else "",
        f"Stage time: {total_s / 60:.1f} min summed over the stages (rows that ran side by side count each); wall time "
        f"of the last invocation: {wall_s / 60:.1f} min.",
    ]
    (out / "table2.md").write_text("\n".join(lines) + "\n")
    _update_model_cards(stages, methods, seeds, rows, sizes)
    return document


def _datasets_description(datasets: dict[str, str | None]) -> str:
    """Where the rows' exploration datasets are, in words (`datasets`: row -> its dataset folder or None)."""
    written = [row for row, folder in datasets.items() if folder]
    if len(written) == len(datasets):
        return "Exploration datasets (LeRobot v3): `runs/explore_<method>_seed<seed>/dataset`."
    if not written:
        return "Exploration datasets: not written (`--no-datasets`); the episodes are in `runs/explore_*/episodes`."
    return f"Exploration datasets (LeRobot v3): written for {', '.join(written)} only (`runs/explore_<row>/dataset`)."


def _bc_tuples_description(policy_options: dict) -> str:
    """How BC drew its tuples and augmented them, in words ("" for all tuples unaugmented, the paper's)."""
    shift = policy_options.get("bc_shift", 0)
    augmented = f", shifted on the table by up to {shift} px (images, targets and state together)" if shift else ""
    if policy_options["bc_tuples"] == "all":
        tuples = ""
    elif policy_options["bc_tuples"] == "waypoint":
        tuples = (
            " on the starts of the waypoint chunks only (the exploration rule's moves, not the policy's own chunks)"
        )
    else:
        tuples = (
            f" on contact tuples only (an object moved > {1000 * policy_options['contact_threshold']:g} mm during the "
            f"chunk, plus {policy_options['contact_window']} transitions of approach; privileged simulator state)"
        )
    return tuples + augmented


def _goal_clearance_description(goal_clearance: float) -> str:
    """How the goal-model rows redrew their goals, in words ("" without `goal_clearance`, the paper's)."""
    if not goal_clearance:
        return ""
    from affordhub.exploration.rollout import GOAL_REDRAWS

    return (
        f"; the goal models' goals (ours, CVAE, Pix2Pix) that put their object less than {goal_clearance} m beside "
        f"another object are drawn again, up to {GOAL_REDRAWS} times (not the paper's)"
    )


def _noise_description(policy_options: dict) -> str:
    """The exploration noise of every row, in words."""
    per = "planned chunk" if policy_options["noise_mode"] == "chunk" else "action"
    text = f"N(0, {policy_options['noise_std']}^2) drawn per {per}"
    probability = policy_options["random_waypoint_prob"]
    if probability and policy_options["waypoint_targets"] in ("goal", "goal_pick"):
        text += (
            f", a chunk replaced with probability {probability} by a push of the object the goal image shows moved "
            + (
                "(a pick-and-place onto the other object when it shows it stacked there; "
                if policy_options["waypoint_targets"] == "goal_pick"
                else "("
            )
            + "a random waypoint over the objects when it shows none)"
        )
    elif probability:
        text += f", a chunk replaced by a random waypoint over the objects with probability {probability}"
    return text


def _update_model_cards(stages, methods, seeds, rows, sizes: Budget) -> None:
    """Write each trained policy's Table II row (and the budget) into its training metadata and model card."""
    for method in methods:
        for seed in range(seeds):
            record_evaluation_in_card(
                stages[f"explore_{method}_seed{seed}"]["policy_dir"],
                stages[f"eval_{method}_seed{seed}"]["final"],
                sizes.eval_episodes_per_goal,
                budget=sizes.name,
            )


def _plot_curves(curves: dict[str, dict[int, float]], path: Path, sizes: Budget) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from affordhub.exploration.report import METHOD_TITLES

    figure, axis = plt.subplots(figsize=(6, 4), dpi=120)
    for method, points in curves.items():
        xs = sorted(points)
        axis.plot(xs, [points[x] for x in xs], marker="o", label=METHOD_TITLES[method])
    axis.set_xlabel("exploration episodes")
    axis.set_ylabel("success on the test goals, all tasks (%)")
    axis.set_title(f"Table II learning curves (budget {sizes.name})")
    axis.set_ylim(-2, 102)
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
    return path
