"""Table II's rows side by side against one row at a time: `experiment table2 --rows-at-once 2` vs `1`.

Both runs are `run_table2` on the same rows (default: oracle goals and no goals, 2 seeds: 4 rows, no goal model to
train), the same budget (default `full`, its exploration resized by `--episodes`) and `--workers`, into fresh
folders: one row at a time, each exploration and evaluation with all the workers (what every `experiment table2`
ran before `--rows-at-once` existed), then `--rows-at-once` rows at a time, each with `workers // rows_at_once` processes. The
encoder is a randomly initialised `small`-preset policy (the cost of a trained one). Timed: the rows' stages only
(the report, the references and the videos are the same work in both runs and are left out). Printed: the wall
time of each run, the ratio (one at a time / side by side; > 1 is faster), and whether the two tables are
identical (they must be).

    MUJOCO_GL=egl python benchmarks/table2_rows.py [--episodes 40] [--workers 2] [--rows-at-once 2] [--learner paper]

`--learner push-rule-ablation` runs the measured Table II's learner (README; `affordhub.exploration.options.LEARNERS`)
instead of the paper's: the keypoint_state head planning 4 actions, waypoint chunks pushing what the goal shows
moved, BC on their starts.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from affordhub.exploration.options import LEARNERS  # noqa: E402  (after MUJOCO_GL)


def timed_rows(out: Path, rows_at_once: int, options, learner) -> float:
    """Run the table into `out`; the wall seconds of its rows (from the first row stage's start to the last's end)."""
    from dataclasses import replace

    import affordhub.experiments.table2.rows as rows
    from affordhub.experiments.table2 import run_table2

    original, spans = rows.run_rows, []

    def timed(*args, **kwargs):
        start = time.perf_counter()
        original(*args, **kwargs)
        spans.append(time.perf_counter() - start)

    rows.run_rows = timed
    try:
        run_table2(out, replace(options, rows_at_once=rows_at_once, no_progress=True), learner)
    finally:
        rows.run_rows = original
    return spans[0]


def load_average() -> str:
    """The 1, 5 and 15 minute load averages (Linux)."""
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", default="full", choices=["small", "full"])
    parser.add_argument("--methods", default="oracle,none")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=40, help="exploration episodes per row")
    parser.add_argument("--episodes-per-round", type=int, default=20)
    parser.add_argument("--updates-per-round", type=int, help="default: the budget's (full: 60)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rows-at-once", type=int, default=2)
    parser.add_argument("--learner", choices=list(LEARNERS), default="paper", help="named learner options")
    args = parser.parse_args()

    import torch

    from affordhub.experiments.table2 import Table2Options
    from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy

    with tempfile.TemporaryDirectory(prefix="affordhub-bench-table2-") as scratch:
        encoder = Path(scratch) / "encoder"
        torch.manual_seed(0)
        AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="prior")).save_pretrained(encoder)
        options = Table2Options(
            budget=args.budget,
            seeds=args.seeds,
            workers=args.workers,
            model=str(encoder),
            methods=args.methods,
            episodes=args.episodes,
            episodes_per_round=args.episodes_per_round,
            updates_per_round=args.updates_per_round,
        )
        load_before = load_average()
        walls, tables = {}, {}
        for rows_at_once in (1, args.rows_at_once):
            out = Path(scratch) / f"rows_at_once_{rows_at_once}"
            walls[rows_at_once] = timed_rows(out, rows_at_once, options, LEARNERS[args.learner])
            tables[rows_at_once] = json.loads((out / "table2.json").read_text())["rows"]
        rows = args.seeds * len(options.method_names)
        print(
            f"\n{rows} rows, budget {args.budget} ({args.episodes} episodes per row), learner {args.learner}, "
            f"{args.workers} workers; load average before {load_before}, after {load_average()}"
        )
        print(f"one row at a time:        {walls[1]:7.1f} s")
        print(f"{args.rows_at_once} rows at a time:         {walls[args.rows_at_once]:7.1f} s")
        print(f"ratio (speed-up):         {walls[1] / walls[args.rows_at_once]:7.2f}x")
        print(f"identical tables:         {tables[1] == tables[args.rows_at_once]}")


if __name__ == "__main__":
    main()
