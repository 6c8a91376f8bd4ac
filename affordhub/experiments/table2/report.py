"""Table II's report: table2.md, table2.json, the learning curves and each trained policy's model card."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

from affordhub.experiments.table2.budgets import Budget
from affordhub.experiments.table2.options import REFERENCES
from affordhub.experiments.table2.statistics import mean_statistics, summarize_over_seeds
from affordhub.exploration.evaluation import record_evaluation_in_card
from affordhub.exploration.options import LearnerOptions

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


def write_report(
    out: Path,
    state,
    sizes: Budget,
    seeds: int,
    methods,
    model: str,
    goal_models: dict,
    command: str,
    wall_s: float,
    learner: LearnerOptions,
) -> dict:
    """Write table2.md, table2.json and learning_curves.png from the completed stages (`state`), and each trained
    policy's row into its model card; returns the table2.json document."""
    stages = state.stages
    head = learner.head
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
    curve_png = plot_curves(curves, out / "learning_curves.png", sizes)
    datasets = {f"{m}_seed{s}": stages[f"explore_{m}_seed{s}"].get("dataset") for m in methods for s in range(seeds)}
    total_s = sum(v.get("seconds", 0.0) for v in stages.values() if isinstance(v, dict))
    document = {
        "command": command,
        "budget": asdict(sizes),
        "seeds": seeds,
        **asdict(learner),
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
        + {
            "mlp": " (the paper's)",
            "keypoint": " (pixel keypoints, not the paper's)",
            "spatial": " (spatial action maps planning push and pick-and-place primitives, not the paper's)",
        }.get(head, " (pixel keypoints and the hand's state, not the paper's)")
        + (f" planning {chunk} actions at once" if (chunk := learner.action_chunk) > 1 else "")
        + (f", an ensemble of {size} heads" if (size := learner.action_ensemble) > 1 else "")
        + f", hindsight relabelling `{learner.relabel}`{bc_tuples_description(learner)}; exploration noise "
        f"{noise_description(learner)}{goal_clearance_description(learner.goal_clearance)}. "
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
        + datasets_description(datasets),
        "",
        f"Command: `{command}`" if command else "",
        f"Stage time: {total_s / 60:.1f} min summed over the stages (rows that ran side by side count each); wall time "
        f"of the last invocation: {wall_s / 60:.1f} min.",
    ]
    (out / "table2.md").write_text("\n".join(lines) + "\n")
    update_model_cards(stages, methods, seeds, rows, sizes)
    return document


def datasets_description(datasets: dict[str, str | None]) -> str:
    """Where the rows' exploration datasets are, in words (`datasets`: row -> its dataset folder or None)."""
    written = [row for row, folder in datasets.items() if folder]
    if len(written) == len(datasets):
        return "Exploration datasets (LeRobot v3): `runs/explore_<method>_seed<seed>/dataset`."
    if not written:
        return "Exploration datasets: not written (`--no-datasets`); the episodes are in `runs/explore_*/episodes`."
    return f"Exploration datasets (LeRobot v3): written for {', '.join(written)} only (`runs/explore_<row>/dataset`)."


def bc_tuples_description(learner: LearnerOptions) -> str:
    """How BC drew its tuples and augmented them, in words ("" for all tuples unaugmented, the paper's)."""
    shift = learner.bc_shift
    augmented = f", shifted on the table by up to {shift} px (images, targets and state together)" if shift else ""
    if learner.bc_tuples == "all":
        tuples = ""
    elif learner.bc_tuples == "waypoint":
        tuples = (
            " on the starts of the waypoint chunks only (the exploration rule's moves, not the policy's own chunks)"
        )
    else:
        tuples = (
            f" on contact tuples only (an object moved > {1000 * learner.contact_threshold:g} mm during the "
            f"chunk, plus {learner.contact_window} transitions of approach; privileged simulator state)"
        )
    return tuples + augmented


def goal_clearance_description(goal_clearance: float) -> str:
    """How the goal-model rows redrew their goals, in words ("" without `goal_clearance`, the paper's)."""
    if not goal_clearance:
        return ""
    from affordhub.exploration.options import GOAL_REDRAWS

    return (
        f"; the goal models' goals (ours, CVAE, Pix2Pix) that put their object less than {goal_clearance} m beside "
        f"another object are drawn again, up to {GOAL_REDRAWS} times (not the paper's)"
    )


def noise_description(learner: LearnerOptions) -> str:
    """The exploration noise of every row, in words."""
    if learner.head == "spatial":
        return (
            f"primitives sampled from the policy's heatmaps at temperature {learner.heatmap_temperature}, each "
            f"replaced with probability {learner.random_waypoint_prob} by a uniformly random primitive in the workspace"
        )
    per = "planned chunk" if learner.noise_mode == "chunk" else "action"
    text = f"N(0, {learner.noise_std}^2) drawn per {per}"
    probability = learner.random_waypoint_prob
    if probability and learner.waypoint_targets in ("goal", "goal_pick"):
        text += (
            f", a chunk replaced with probability {probability} by a push of the object the goal image shows moved "
            + (
                "(a pick-and-place onto the other object when it shows it stacked there; "
                if learner.waypoint_targets == "goal_pick"
                else "("
            )
            + "a random waypoint over the objects when it shows none)"
        )
    elif probability:
        text += f", a chunk replaced by a random waypoint over the objects with probability {probability}"
    return text


def update_model_cards(stages, methods, seeds, rows, sizes: Budget) -> None:
    """Write each trained policy's Table II row (and the budget) into its training metadata and model card."""
    for method in methods:
        for seed in range(seeds):
            record_evaluation_in_card(
                stages[f"explore_{method}_seed{seed}"]["policy_dir"],
                stages[f"eval_{method}_seed{seed}"]["final"],
                sizes.eval_episodes_per_goal,
                budget=sizes.name,
            )


def plot_curves(curves: dict[str, dict[int, float]], path: Path, sizes: Budget) -> Path:
    """The learning curves (`curves`: method -> episodes -> overall success %) as a PNG at `path`."""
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
