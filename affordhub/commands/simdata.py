"""`affordhub simdata OUT --episodes N`: render simulated passive interaction data into a LeRobot dataset."""

from __future__ import annotations

import argparse
from pathlib import Path

from affordhub.commands import report_error


def register(subparsers) -> None:
    """Add the `simdata` subcommand (the shared writer options plus the simulation options)."""
    from dataset_builders.cli import add_common_arguments, add_source_arguments
    from dataset_builders.sim import SimSource

    parser = subparsers.add_parser(
        "simdata",
        help="generate simulated Panda pushes/lifts/stacks as a LeRobot dataset (no download)",
        description="Render scripted pushes, pick-and-places and stacks with randomized objects in the MuJoCo "
        "Panda scene into a LeRobot v3 dataset with the builders' schema (observation.image, observation.state, "
        "action, task).",
    )
    parser.add_argument("out", type=Path, metavar="OUT", help="the LeRobot dataset folder to write")
    add_source_arguments(parser, SimSource, title="simulation")
    add_common_arguments(parser)
    parser.set_defaults(func=run_simdata, user_errors=(ValueError,))


def run_simdata(args: argparse.Namespace) -> int:
    """Generate the dataset; 0 when episodes were written, 1 when none could be, 2 on bad arguments."""
    import time

    from dataset_builders.cli import print_submission, print_summary, run_conversion, source_options_from_args
    from dataset_builders.conversion import ConversionReport
    from dataset_builders.sim import SimSource

    source = SimSource(SimSource.default_src(), source_options_from_args(SimSource, args), image_size=args.size)
    started = time.perf_counter()
    report = run_conversion(source, args)
    elapsed = time.perf_counter() - started
    if not isinstance(report, ConversionReport):  # --executor slurm: submitted, not run
        print_submission(report)
        return 0
    print_summary(report)
    if report.episodes_written == 0:
        report_error(args.prog, "no episode could be generated (see the skipped items above)")
        return 1
    if not report.resumed:
        how = f"{args.tasks or 1} local task(s)" if args.executor else f"{args.workers or 1} worker(s)"
        print(f"{report.episodes_written / max(elapsed, 1e-9):.2f} episodes/s with {how}")
    from affordhub.sim.interaction import format_interaction
    from affordhub.sim.simdata import dataset_interactions

    stats = dataset_interactions(args.out)
    print(f"interaction over {stats['episodes']} episodes (true simulator state): {format_interaction(stats)}")
    return 0
