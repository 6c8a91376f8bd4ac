"""`affordhub experiment table2`: the paper's Table II in the simulator, end to end.

    affordhub experiment table2 --out DIR [--budget small|full] [--seeds 3] [--workers 2] [--rows-at-once K]
                                [--resume]
                                [--episodes N] [--episodes-per-round K] [--updates-per-round M]
                                [--model RUN2/policy] [--cvae RUN3/model] [--pix2pix RUN4/model]
                                [--learner spatial|paper|push-rule-ablation] [--head ...] ...
                                [--no-datasets]

Trains the goal models on simulated passive data (or takes the given ones), explores and trains one policy per
method and seed, evaluates each on the test goals of push / pick_place / stack, and writes DIR/table2.md,
DIR/table2.json, DIR/learning_curves.png, DIR/goals/*.png, DIR/videos/ and each row's exploration as a LeRobot dataset
(DIR/runs/explore_<method>_seed<seed>/dataset; not with --no-datasets). `--budget small` is sized for about
15 minutes on a 2-core machine, `full` for about 2 hours; `toy` is the test suite's. The learner's options (`--learner
NAME`, default `spatial`, and the flags that override it: the head, the action chunk, the ensemble, the exploration
noise, the BC tuples; `affordhub.exploration.options`, the same as `affordhub explore`'s) apply identically to every
method;
`--goal-clearance` to every method that samples goals from a goal model (ours, CVAE, Pix2Pix).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path


def register(subparsers) -> None:
    """Add `affordhub experiment table2`."""
    from affordhub.experiments.table2 import Table2Options
    from affordhub.exploration.options import LEARNERS, LearnerOptions, learner_help
    from affordhub.utils.options import add_arguments

    parser = subparsers.add_parser(
        "experiment",
        help="run a paper experiment end to end (table2)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    experiments = parser.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)
    table2 = experiments.add_parser(
        "table2",
        help="Table II: goal-reaching success after exploration, per method",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    table2.add_argument("--out", required=True, help="output folder")
    add_arguments(table2, Table2Options)
    learner = table2.add_argument_group("learner (every method alike)")
    learner.add_argument("--learner", choices=list(LEARNERS), default="spatial", metavar="NAME", help=learner_help())
    add_arguments(learner, LearnerOptions, preset="--learner")
    table2.set_defaults(func=run, user_errors=(ValueError, FileNotFoundError))


def run(args: argparse.Namespace) -> int:
    """Run the experiment; returns the exit code (errors are reported by `affordhub.cli`)."""
    from affordhub.experiments import Table2Options, run_table2
    from affordhub.exploration.options import LEARNERS, LearnerOptions
    from affordhub.utils.options import from_arguments

    command = "affordhub " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if "experiment" in sys.argv[1:3] else ""
    document = run_table2(
        args.out,
        from_arguments(Table2Options, args),
        from_arguments(LearnerOptions, args, base=LEARNERS[args.learner]),
        command=command,
    )
    print(Path(args.out, "table2.md").read_text())
    print(f"total stage time {document['total_stage_seconds'] / 60:.1f} min; outputs in {args.out}/")
    return 0
