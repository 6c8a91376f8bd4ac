"""Evaluation outputs: `eval_info.json` in lerobot-eval's shape and a Table-II-style markdown report.

`eval_info.json` is a superset of what `lerobot-eval` (0.6.1) writes, so tools reading one read the other:
- `per_task`: one entry per (task, test goal), `{"task_group", "task_id", "metrics": {"sum_rewards",
  "max_rewards", "successes", "video_paths"}}` as `eval_policy_all` writes, plus that goal's `aggregated`
  (the `per_group` keys below);
- `per_group`: per task, `avg_sum_reward`, `avg_max_reward`, `pc_success`, `n_episodes`, `video_paths`,
  plus ours: `n_successes`, `ci95_low`/`ci95_high` (percent, Wilson score), `n_unstable`, `n_errors`,
  `avg_steps`, `interaction` (`affordhub.sim.interaction.summarize_interactions` over its episodes: shares
  of episodes that moved / lifted / stacked an object, final displacement);
- `overall`: the same over every episode, plus `eval_s`, `eval_ep_s`;
- `per_episode`: lerobot's single-env records (`episode_ix`, `sum_reward`, `max_reward`, `success`, `seed`)
  plus `task`, `goal_index`, `trial`, `steps`, `ever_success`, `unstable`, `unstable_reason`, `error`,
  `interaction` (that episode's `InteractionStats.as_dict()`).
"""

from __future__ import annotations

import os
from dataclasses import asdict
from pathlib import Path

from affordhub.evaluation.results import EpisodeResult, TaskSummary
from affordhub.evaluation.stats import wilson_interval
from affordhub.sim.interaction import format_interaction, summarize_interactions
from affordhub.sim.registry import TASKS
from affordhub.utils.files import write_json_atomic, write_text_atomic


def task_title(task: str) -> str:
    """The task's column title in results tables (its registry title), or the name of an unregistered task."""
    return TASKS[task].title if task in TASKS else task


def summarize_episodes(name: str, episodes: list[EpisodeResult]) -> TaskSummary:
    """Success count, percentage and 95% Wilson interval (percent) of a group of episodes."""
    n = len(episodes)
    successes = sum(ep.success for ep in episodes)
    low, high = wilson_interval(successes, n)
    return TaskSummary(
        task=name,
        n_episodes=n,
        n_successes=successes,
        pc_success=100.0 * successes / n,
        ci95=(100.0 * low, 100.0 * high),
        n_unstable=sum(ep.unstable for ep in episodes),
        n_errors=sum(bool(ep.error) for ep in episodes),
    )


def summarize(results: list[EpisodeResult], tasks: list[str]) -> tuple[dict[str, TaskSummary], TaskSummary]:
    """Per-task summaries (in `tasks` order) and the overall one."""
    per_task = {task: summarize_episodes(task, [r for r in results if r.task == task]) for task in tasks}
    return per_task, summarize_episodes("overall", results)


def _group_metrics(summary: TaskSummary, episodes: list[EpisodeResult]) -> dict:
    n = len(episodes)
    return {
        "avg_sum_reward": sum(ep.sum_reward for ep in episodes) / n,
        "avg_max_reward": sum(ep.max_reward for ep in episodes) / n,
        "pc_success": summary.pc_success,
        "n_episodes": n,
        "n_successes": summary.n_successes,
        "ci95_low": summary.ci95[0],
        "ci95_high": summary.ci95[1],
        "n_unstable": summary.n_unstable,
        "n_errors": summary.n_errors,
        "avg_steps": sum(ep.steps for ep in episodes) / n,
        "video_paths": [ep.video_path for ep in episodes if ep.video_path],
        "interaction": summarize_interactions([ep.interaction for ep in episodes if ep.interaction]),
    }


def eval_info(
    policy_spec,
    results: list[EpisodeResult],
    tasks: list[str],
    per_task: dict[str, TaskSummary],
    overall: TaskSummary,
    goals_per_task: dict[str, int],
    *,
    episodes: int,
    seed: int,
    workers: int,
    random_goals: bool,
    eval_s: float,
    n_planned: int,
) -> dict:
    """The `eval_info.json` document (see the module docstring for its shape)."""
    cells: dict[tuple[str, int | None], list[EpisodeResult]] = {}
    for r in results:
        cells.setdefault((r.task, r.goal_index), []).append(r)
    per_task_entries = [
        {
            "task_group": task,
            "task_id": -1 if goal is None else goal,
            "metrics": {
                "sum_rewards": [ep.sum_reward for ep in eps],
                "max_rewards": [ep.max_reward for ep in eps],
                "successes": [ep.success for ep in eps],
                "video_paths": [ep.video_path for ep in eps if ep.video_path],
            },
            "aggregated": _group_metrics(summarize_episodes(task, eps), eps),
        }
        for (task, goal), eps in cells.items()
    ]
    per_episode = []
    for r in results:
        record = asdict(r)
        per_episode.append({"episode_ix": record.pop("index"), **record})
    overall_metrics = _group_metrics(overall, results)
    overall_metrics.update(eval_s=eval_s, eval_ep_s=eval_s / len(results))
    return {
        "policy": policy_spec.label,
        "policy_kind": policy_spec.kind,
        "policy_source": policy_spec.source or policy_spec.kind,
        "config": {
            "tasks": tasks,
            "episodes_per_goal": episodes,
            "test_goals": goals_per_task,
            "random_goals": random_goals,
            "seed": seed,
            "workers": workers,
            "image_size": policy_spec.image_size,
            "action_mode": policy_spec.action_mode,
            "success": "task predicate at the last step",
            "interval": "95% Wilson score",
        },
        "interrupted": len(results) < n_planned,
        "n_planned_episodes": n_planned,
        "per_task": per_task_entries,
        "per_group": {task: _group_metrics(per_task[task], [r for r in results if r.task == task]) for task in tasks},
        "overall": overall_metrics,
        "per_episode": per_episode,
    }


def write_eval_info(info: dict, path: Path) -> Path:
    """Write `eval_info.json` (all or nothing: a temp file renamed into place)."""
    return write_json_atomic(path, info, indent=2, allow_nan=False, newline=True)


def _cell(group: dict | None) -> str:
    if group is None:
        return "–"
    return (
        f"{group['pc_success']:.0f}% [{group['ci95_low']:.0f}, {group['ci95_high']:.0f}] "
        f"({group['n_successes']}/{group['n_episodes']})"
    )


def format_results_table(infos: list[dict]) -> str:
    """A markdown table like the paper's Table II: one row per evaluated policy, one column per task.

    Cells read `70% [48, 85] (14/20)`: success rate, 95% Wilson score interval, successes / episodes.
    """
    tasks: list[str] = []
    for info in infos:
        tasks += [t for t in info["config"]["tasks"] if t not in tasks]
    header = ["Policy", *[task_title(t) for t in tasks], "Overall"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for info in infos:
        cells = [_cell(info["per_group"].get(t)) for t in tasks]
        lines.append("| " + " | ".join([info["policy"], *cells, _cell(info["overall"])]) + " |")
    return "\n".join(lines) + "\n"


def write_results_md(infos: list[dict], path: Path) -> Path:
    """`results.md`: the table, how it was measured, unstable/failed episodes, and the rollout media."""
    cfg = infos[0]["config"]
    goals = (
        "randomized goals"
        if cfg["random_goals"]
        else "test goals " + ", ".join(f"{t}: {n}" for t, n in cfg["test_goals"].items())
    )
    parts = [
        "# Goal-reaching success (Table II protocol)\n",
        f"Success rate over {cfg['episodes_per_goal']} trials per goal ({goals}), seed {cfg['seed']}, "
        f"{cfg['image_size']}x{cfg['image_size']} observations. Brackets: 95% Wilson score interval; "
        "success is the task predicate on the true object state at the last step of the episode; unstable "
        "or crashed episodes count as failures.\n",
        format_results_table(infos),
    ]
    for info in infos:
        if info.get("interrupted"):
            parts.insert(
                2,
                f"**{info['policy']}: interrupted**, {info['overall']['n_episodes']} of "
                f"{info['n_planned_episodes']} planned episodes ran; its rates cover only those.\n",
            )
    for info in infos:
        per_goal = [
            f"{task_title(t['task_group'])} "
            f"{'random' if t['task_id'] < 0 else 'goal ' + str(t['task_id'])}: "
            f"{sum(t['metrics']['successes'])}/{len(t['metrics']['successes'])}"
            for t in info["per_task"]
        ]
        parts.append(f"{info['policy']}, per goal: " + ", ".join(per_goal))
        interactions = [
            f"{task_title(t)} {format_interaction(g['interaction'])}"
            for t, g in info["per_group"].items()
            if g.get("interaction", {}).get("episodes")
        ]
        if interactions:
            parts.append(
                f"\n{info['policy']}, interaction ({info['config'].get('action_mode', 'delta')} actions; "
                "true simulator state): " + "; ".join(interactions)
            )
        problems = [ep for ep in info["per_episode"] if ep["unstable"] or ep["error"]]
        if problems:
            parts.append(f"\n**{info['policy']}: {len(problems)} episode(s) without an honest score**\n")
            for ep in problems:
                why = f"unstable: {ep['unstable_reason']}" if ep["unstable"] else f"error: {ep['error']}"
                parts.append(f"- {ep['task']} goal {ep['goal_index']} trial {ep['trial']} (seed {ep['seed']}): {why}")
        media = [ep for ep in info["per_episode"] if ep["video_path"]]
        if media:
            parts.append(f"\n**{info['policy']}: rollouts** (observation | goal | side camera)\n")
            for ep in media:  # links relative to results.md, wherever the runs' videos are
                video = os.path.relpath(ep["video_path"], path.parent)
                sheet = os.path.relpath(ep["contact_sheet_path"], path.parent) if ep["contact_sheet_path"] else ""
                mark = "success" if ep["success"] else "failure"
                parts.append(
                    f"- {ep['task']} goal {ep['goal_index']} trial {ep['trial']} ({mark}): [{video}]({video})"
                    + (f" · ![]({sheet})" if sheet else "")
                )
    return write_text_atomic(path, "\n".join(parts) + "\n")
