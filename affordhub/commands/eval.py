"""`affordhub eval`: success rates of a policy on the Panda test goals (and `affordhub eval-table` to compare runs)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from affordhub.sim.registry import TASK_NAMES

DEFAULT_TASKS = ",".join(TASK_NAMES)


def register(subparsers) -> None:
    """Add the `eval` and `eval-table` subcommands."""
    parser = subparsers.add_parser(
        "eval",
        help="evaluate a policy on the push / pick_place / stack test goals",
        description="Run a policy on each task's fixed test goals (--episodes trials per goal, as the paper's "
        "Table II: 2 goals x 10) and write DIR/eval_info.json (lerobot-eval's shape), DIR/results.md "
        "(success with 95% Wilson intervals) and DIR/videos/*.mp4|png.",
    )
    parser.add_argument(
        "--policy",
        required=True,
        metavar="PATH_OR_REPO|scripted|random",
        help="a LeRobot policy directory (save_pretrained output, e.g. .../pretrained_model) or Hub "
        "repo id; or 'scripted' (privileged expert) / 'random'",
    )
    parser.add_argument("--tasks", default=DEFAULT_TASKS, help=f"comma-separated tasks (default: {DEFAULT_TASKS})")
    parser.add_argument("--episodes", type=int, default=10, help="trials per test goal (default: 10)")
    parser.add_argument("--seed", type=int, default=0, help="run seed; episode seeds derive from it (default: 0)")
    parser.add_argument(
        "--workers", type=int, default=1, help="parallel worker processes; results do not depend on it (default: 1)"
    )
    parser.add_argument("--videos", type=int, default=2, help="episodes per task recorded as mp4 + png (default: 2)")
    parser.add_argument("--device", default="cpu", help="torch device for a learned policy (default: cpu)")
    parser.add_argument(
        "--random-goals",
        action="store_true",
        help="evaluate --episodes randomized goals per task instead of the fixed test goals",
    )
    parser.add_argument(
        "--action-mode",
        choices=("delta", "position"),
        help="the env's action mode (default: the one the policy folder records, 'delta' for "
        "scripted / random and for folders that record none); a mismatch is an error",
    )
    parser.add_argument("--label", help="row name in results.md (default: derived from --policy)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing DIR/eval_info.json")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR", help="output directory")
    parser.set_defaults(func=run_eval)

    table = subparsers.add_parser(
        "eval-table",
        help="merge eval runs into one Table-II-style markdown table",
        description="Read DIR/eval_info.json of several `affordhub eval` runs and print (or write) one table, "
        "one row per policy.",
    )
    table.add_argument("runs", nargs="+", type=Path, metavar="DIR", help="output directories of `affordhub eval`")
    table.add_argument("--out", type=Path, help="write the markdown here instead of printing it")
    table.set_defaults(func=run_eval_table)


def _print_summary(result) -> None:
    from affordhub.evaluation.report import task_title
    from affordhub.sim.interaction import format_interaction, summarize_interactions

    print(f"\n{result.policy}: {len(result.episodes)} episodes in {result.eval_s:.1f} s")
    for task, summary in [*result.per_task.items(), ("Overall", result.overall)]:
        low, high = summary.ci95
        stats = summarize_interactions(
            [ep.interaction for ep in result.episodes if ep.interaction and task in (ep.task, "Overall")]
        )
        print(
            f"  {task_title(task):<15} {summary.pc_success:5.1f}%  95% CI [{low:5.1f}, {high:5.1f}]"
            f"  ({summary.n_successes}/{summary.n_episodes})"
            + (f"  interaction: {format_interaction(stats)}" if stats["episodes"] else "")
        )
    for ep in result.problem_episodes:
        why = f"unstable ({ep.unstable_reason})" if ep.unstable else f"error ({ep.error})"
        print(f"  ! {ep.task} goal {ep.goal_index} trial {ep.trial} seed {ep.seed}: {why} -> counted as failure")
    print(
        f"  wrote {result.eval_info_path}, {result.results_md_path}"
        + (f", {len(result.video_paths)} videos in {result.video_paths[0].parent}" if result.video_paths else "")
    )


def run_eval(args: argparse.Namespace) -> int:
    """Run `affordhub eval`; exit 0 when every episode ran (1 if some raised, 2 on a bad request, 130 on Ctrl-C)."""
    from affordhub.evaluation import evaluate

    try:
        result = evaluate(
            args.policy,
            args.tasks.split(","),
            episodes=args.episodes,
            seed=args.seed,
            workers=args.workers,
            out=args.out,
            videos=args.videos,
            progress=not args.no_progress,
            device=args.device,
            random_goals=args.random_goals,
            label=args.label,
            overwrite=args.overwrite,
            action_mode=args.action_mode,
        )
    except KeyboardInterrupt:
        print("affordhub eval: interrupted before any episode finished; nothing written", file=sys.stderr)
        return 130
    _print_summary(result)
    if result.interrupted:
        print(
            f"affordhub eval: interrupted after {len(result.episodes)} of {result.n_planned} episodes; "
            f"partial results in {result.eval_info_path}",
            file=sys.stderr,
        )
        return 130
    errored = [ep for ep in result.episodes if ep.error]
    if errored:
        print(
            f"affordhub eval: {len(errored)} episode(s) raised an error (first: {errored[0].error}); "
            f"see {result.eval_info_path}",
            file=sys.stderr,
        )
        return 1
    return 0


def run_eval_table(args: argparse.Namespace) -> int:
    """Run `affordhub eval-table`: one markdown table from several eval directories."""
    from affordhub.evaluation import EvalError
    from affordhub.evaluation.report import format_results_table

    infos = []
    for run in args.runs:
        path = run / "eval_info.json" if run.is_dir() else run
        try:
            info = json.loads(path.read_text())
        except (OSError, ValueError) as err:
            raise EvalError(f"{path}: cannot read it ({type(err).__name__}: {err})") from err
        if (
            not isinstance(info, dict)
            or not isinstance(info.get("per_group"), dict)
            or "tasks" not in info.get("config", {})
        ):
            raise EvalError(f"{path}: not an `affordhub eval` eval_info.json (no per_group / config.tasks)")
        infos.append(info)
    table = format_results_table(infos)
    if args.out:
        args.out.write_text(table)
        print(f"wrote {args.out}")
    else:
        print(table, end="")
    return 0
