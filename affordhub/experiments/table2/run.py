"""`run_table2`: Table II's stages in order, each recorded in OUT/table2_state.json (see the package's docstring)."""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import affordhub.experiments.table2.report as report
import affordhub.experiments.table2.rows as rows
import affordhub.experiments.table2.stages as stages
from affordhub.experiments.table2.budgets import BUDGETS, ExperimentError, resize_exploration
from affordhub.experiments.table2.options import METHOD_ORDER, STATE_FILE, Table2Options
from affordhub.exploration.options import SPATIAL, ExplorationSizes, LearnerOptions
from affordhub.utils.files import prepare_output_dir
from affordhub.utils.stages import RunState, run_stage


def run_table2(
    out: str | Path,
    options: Table2Options | None = None,
    learner: LearnerOptions = SPATIAL,
    command: str = "",
) -> dict[str, Any]:
    """Run the experiment into `out` (`options`: default `Table2Options()`); returns the table2.json document.

    `options.episodes`, `episodes_per_round` and `updates_per_round` resize the budget's exploration
    (`resize_exploration`). `learner` (the head, its BC, the exploration noise; `LearnerOptions`) is the same for
    every method: only the goal sampler / explorer differs between rows; its `goal_clearance` (not the paper's)
    redraws the goals of every goal-model method (ours, CVAE, Pix2Pix) alike, the other methods sample none.
    `options.rows_at_once` (default: `workers`) rows explore and evaluate at the same time, each with `workers //
    rows_at_once` processes (`rows.run_rows`); the results do not depend on it. `options.no_datasets` leaves out each
    row's LeRobot dataset export (`RUN/dataset`), about a quarter of a row's exploration time; the table does not
    depend on it. `command` is the command line table2.md quotes.
    """
    options = Table2Options() if options is None else options
    if options.budget not in BUDGETS:
        raise ExperimentError(f"unknown budget {options.budget!r}; choose one of {', '.join(BUDGETS)}")
    sizes = resize_exploration(
        BUDGETS[options.budget], options.episodes, options.episodes_per_round, options.updates_per_round
    )
    seeds = sizes.seeds if options.seeds is None else options.seeds
    workers, progress, datasets = options.workers, not options.no_progress, not options.no_datasets
    rows_at_once = workers if options.rows_at_once is None else options.rows_at_once
    methods = options.method_names
    unknown = [m for m in methods if m not in METHOD_ORDER]
    if unknown or not methods:
        raise ExperimentError(f"unknown methods {unknown}; choose from {', '.join(METHOD_ORDER)}")
    if seeds < 1 or workers < 1 or rows_at_once < 1:
        raise ExperimentError(
            f"--seeds ({seeds}), --workers ({workers}) and --rows-at-once ({rows_at_once}) must be >= 1"
        )
    from affordhub.exploration.rollout import GOAL_MODEL_METHODS, OPTIONS_BEFORE_THEY_EXISTED, ExploreConfig

    try:  # the checks that need an explorer (a goal model's, for goal_clearance), before anything is written
        ExploreConfig.of(ExplorationSizes(), learner, method="ours", encoder="", goal_model="ours")
    except ValueError as error:
        raise ExperimentError(str(error)) from None
    if learner.goal_clearance and not set(methods) & set(GOAL_MODEL_METHODS):
        raise ExperimentError(
            f"--goal-clearance redraws goal-model goals ({', '.join(GOAL_MODEL_METHODS)}); "
            f"none of the methods {', '.join(methods)} samples any"
        )
    out = Path(out)
    prepare_output_dir(
        out,
        error=ExperimentError,
        inputs=[path for path in (options.model, options.cvae, options.pix2pix) if path],
        resume=options.resume,
        can_overwrite=False,
    )
    out.mkdir(parents=True, exist_ok=True)
    state = RunState.load(out, STATE_FILE)
    started = time.perf_counter()
    model, cvae, pix2pix = options.model, options.cvae, options.pix2pix
    settings = {
        "budget": asdict(sizes),
        "seeds": seeds,
        "workers": workers,
        "methods": list(methods),
        **asdict(learner),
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
            lambda: stages.stage_data(out, sizes, workers, progress),
        )
    if model is None:
        run_stage(
            state,
            "affordance",
            f"affordance model ({sizes.goal_recipe} recipe): VQ-VAE {sizes.vqvae_steps} + prior {sizes.prior_steps} steps",
            lambda: stages.stage_affordance(out, state, sizes, progress),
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
                lambda kind=kind: stages.stage_baseline(out, state, kind, sizes, progress),
            )
            given = state.stages[kind]["model_dir"]
        goal_models[kind] = given
    run_stage(
        state,
        "goals",
        "goal grids for the evaluation scenes",
        lambda: stages.stage_goal_grids(out, goal_models, methods),
    )

    table_rows = [(method, seed) for seed in range(seeds) for method in methods]
    configs = {(m, s): rows.explore_config(m, s, model, goal_models, sizes, learner) for m, s in table_rows}
    rows.run_rows(out, state, configs, sizes, rows_at_once, workers, datasets, progress)
    run_stage(
        state,
        "references",
        "scripted expert and random actions on the same test goals",
        lambda: stages.stage_references(out, sizes, seeds, workers, progress),
    )
    run_stage(state, "videos", "exploration videos", lambda: stages.stage_videos(out, methods))
    return report.write_report(
        out, state, sizes, seeds, methods, model, goal_models, command, time.perf_counter() - started, learner
    )
