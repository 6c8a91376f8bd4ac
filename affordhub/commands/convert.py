"""`affordhub convert <source> SRC OUT` and `affordhub merge OUT DATASET...`."""

from __future__ import annotations

import argparse
from pathlib import Path

from affordhub.commands import report_error


def register(subparsers) -> None:
    """Add the `convert` (one sub-subcommand per registered source) and `merge` subcommands."""
    import dataset_builders  # noqa: F401  (registers the built-in sources)
    from dataset_builders.base import SOURCES
    from dataset_builders.cli import add_common_arguments, add_source_arguments

    convert = subparsers.add_parser(
        "convert",
        help="convert a source dataset (SSv2, Berkeley VAL, CoStar) into a LeRobot v3 dataset",
        description="Convert a source dataset into a LeRobot v3 dataset of square RGB frames.",
    )
    sources = convert.add_subparsers(dest="source", metavar="SOURCE", required=True)
    for name, source_cls in sorted(SOURCES.items()):
        parser = sources.add_parser(name, help=source_cls.description.split(":")[0], description=source_cls.description)
        parser.add_argument("src", type=Path, metavar="SRC", help="the source dataset folder")
        parser.add_argument("out", type=Path, metavar="OUT", help="the LeRobot dataset folder to write")
        add_source_arguments(parser, source_cls)
        add_common_arguments(parser)
        parser.set_defaults(func=run_convert, source_cls=source_cls)

    merge = subparsers.add_parser(
        "merge",
        help="join converted datasets (e.g. shards) into one with lerobot's aggregate_datasets",
        description="Join LeRobot datasets in the given order, e.g. the shards 0..K-1 of one conversion.",
    )
    merge.add_argument("out", type=Path, metavar="OUT", help="the merged dataset folder to write")
    merge.add_argument("inputs", type=Path, nargs="+", metavar="DATASET", help="dataset folders, in order")
    merge.add_argument("--repo-id", default=None, help="repo id of the merged dataset (default: local/<OUT name>)")
    merge.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    merge.set_defaults(func=run_merge)


def run_convert(args: argparse.Namespace) -> int:
    """Run one conversion; 0 when episodes were written, 1 when nothing usable came out or the push failed."""
    from dataset_builders.cli import print_submission, print_summary, run_conversion, source_options_from_args
    from dataset_builders.conversion import ConversionReport
    from dataset_builders.hub import HubPushError

    source = args.source_cls(args.src, source_options_from_args(args.source_cls, args))
    try:
        report = run_conversion(source, args)
    except HubPushError as error:
        raise HubPushError(f"{error} (the dataset itself is complete in {args.out})") from error
    if not isinstance(report, ConversionReport):  # --executor slurm: submitted, not run
        print_submission(report)
        return 0
    print_summary(report)
    if report.episodes_written == 0:
        report_error(args.prog, "no episode could be converted (see the skipped items above)")
        return 1
    return 0


def run_merge(args: argparse.Namespace) -> int:
    """Merge datasets; 0 on success, 1 when no input holds an episode (bad input: a ConversionError, exit 2)."""
    from dataset_builders.cli import print_summary
    from dataset_builders.merge import merge_datasets

    report = merge_datasets(args.inputs, args.out, repo_id=args.repo_id, overwrite=args.overwrite)
    print_summary(report)
    if report.episodes_written == 0:
        report_error(args.prog, "none of the inputs holds any episode (see the skipped items above)")
        return 1
    return 0
