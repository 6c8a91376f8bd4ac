"""Reusable CLI wiring for every command that runs the shared writer (`convert`, `simdata`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from affordhub.utils import options as typed_options
from dataset_builders.base import DecodeLimits, Source
from dataset_builders.conversion import MAX_CPUS_PER_TASK, MAX_TASKS, ConversionError, ConvertOptions


def _bounded(kind: type, name: str):
    """The argparse type of the ConvertOptions field `name`: `kind` within the bounds the field declares."""
    return typed_options.number(kind, *typed_options.field_bounds(ConvertOptions, name))


if TYPE_CHECKING:
    from dataset_builders.distributed import ExecutorOptions


def add_source_arguments(parser: argparse.ArgumentParser, source_cls: type[Source], title: str | None = None) -> None:
    """Add the arguments of `source_cls.options_class`, one per field, in a group of the help."""
    group = parser.add_argument_group(title or f"{source_cls.name} options")
    typed_options.add_arguments(group, source_cls.options_class)


def source_options_from_args(source_cls: type[Source], args: argparse.Namespace) -> Any:
    """The `source_cls.options_class` instance of arguments parsed with `add_source_arguments`."""
    return typed_options.from_arguments(source_cls.options_class, args)


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the writer options shared by every source: size, fps, limit, workers, resume, sharding, hub."""
    group = parser.add_argument_group("output")
    group.add_argument("--repo-id", default=None, help="dataset repo id (default: local/<OUT folder name>)")
    group.add_argument(
        "--size",
        type=_bounded(int, "size"),
        default=64,
        help="side of the square RGB frames in pixels (default: 64, the paper's)",
    )
    group.add_argument(
        "--fps",
        type=_bounded(float, "fps"),
        default=None,
        help="subsample to this frame rate (default: the source's rate)",
    )
    group.add_argument(
        "--image-format", choices=("video", "png"), default="video", help="AV1 video (default) or lossless PNG images"
    )
    group.add_argument(
        "--limit",
        type=_bounded(int, "limit"),
        default=None,
        help="convert only the first N work items (videos or files)",
    )
    group.add_argument(
        "--workers",
        type=typed_options.number(int, 1, MAX_TASKS),  # in this process or locally at most MAX_WORKERS (validate)
        default=None,
        help="worker processes decoding and writing in parallel (default: 1); with --executor: ranks running at once (default: local, one per CPU core; slurm, no cap)",
    )
    group.add_argument(
        "--items-per-part",
        type=_bounded(int, "items_per_part"),
        default=200,
        help="work items per resumable part (default: 200)",
    )
    group.add_argument(
        "--num-shards",
        type=_bounded(int, "num_shards"),
        default=1,
        help="convert by hand only contiguous shard I of K (what rank I of --tasks K does); join with `affordhub merge`",
    )
    group.add_argument(
        "--shard-index", type=_bounded(int, "shard_index"), default=0, help="which shard this run converts, 0 <= I < K"
    )
    existing = group.add_mutually_exclusive_group()
    existing.add_argument("--resume", action="store_true", help="continue an interrupted conversion into OUT")
    existing.add_argument("--overwrite", action="store_true", help="delete OUT first")
    group.add_argument(
        "--push-to-hub", action="store_true", help="upload the result to the Hugging Face Hub as --repo-id"
    )
    group.add_argument("--private", action="store_true", help="with --push-to-hub: create a private repo")
    group.add_argument("--no-progress", action="store_true", help="no progress bar")
    limits = parser.add_argument_group("input limits (an item over a limit is skipped with the reason)")
    limits.add_argument(
        "--max-frame-pixels",
        type=_bounded(int, "max_frame_pixels"),
        default=DecodeLimits.max_frame_pixels,
        metavar="N",
        help=f"largest width x height a frame (JPEG, PNG, video) may declare (default: {DecodeLimits.max_frame_pixels})",
    )
    limits.add_argument(
        "--max-episode-mb",
        type=_bounded(int, "max_episode_mb"),
        default=DecodeLimits.max_episode_mb,
        metavar="MB",
        help=f"largest decoded size of one episode's RGB frames in MiB (default: {DecodeLimits.max_episode_mb})",
    )
    add_executor_arguments(parser)


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --executor, --tasks and the Slurm knobs (a datatrove pipeline, see `dataset_builders.distributed`)."""
    group = parser.add_argument_group(
        "datatrove pipeline (rank r of K converts shard r, then one task joins the shards into OUT)"
    )
    group.add_argument(
        "--executor",
        choices=("local", "slurm"),
        default=None,
        help="run as a datatrove pipeline on this machine or on Slurm (default: one conversion in this process)",
    )
    group.add_argument(
        "--tasks",
        type=typed_options.number(int, 1, MAX_TASKS),
        default=None,
        help="with --executor: number of ranks K (default: 1)",
    )
    group.add_argument("--partition", default=None, help="slurm: partition (required with --executor slurm)")
    group.add_argument("--time", default="08:00:00", help="slurm: time limit of each task (default: 08:00:00)")
    group.add_argument(
        "--cpus-per-task",
        type=typed_options.number(int, 1, MAX_CPUS_PER_TASK),
        default=2,
        help="slurm: CPUs of each task (default: 2: decoding thread + writer)",
    )
    group.add_argument("--mem-per-cpu", default="2G", help="slurm: memory per CPU, e.g. 1950M (default: 2G)")
    group.add_argument("--qos", default=None, help="slurm: quality of service (default: none)")
    group.add_argument("--job-name", default=None, help="slurm: job name prefix (default: affordhub-<source>)")
    group.add_argument(
        "--logs-dir",
        type=Path,
        default=None,
        help="slurm: folder for Slurm's output files (default: OUT/.affordhub_work/logs/slurm)",
    )
    group.add_argument(
        "--sbatch-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="slurm: extra sbatch directive, e.g. --sbatch-arg account=robots (repeatable)",
    )
    group.add_argument(
        "--env-command",
        default=None,
        help="slurm: shell command that sets up Python in each task (default: put this Python's bin/ first on PATH)",
    )


def executor_options_from_args(args: argparse.Namespace) -> ExecutorOptions | None:
    """The `ExecutorOptions` for arguments parsed with `add_common_arguments`; None without --executor."""
    from dataset_builders.distributed import ExecutorOptions

    if args.executor is None:
        if args.tasks is not None:
            raise ConversionError("--tasks needs --executor local or --executor slurm")
        return None
    sbatch_args = {}
    for entry in args.sbatch_arg:
        key, equals, value = entry.partition("=")
        if not key.strip():
            raise ConversionError(f"--sbatch-arg takes KEY=VALUE, got {entry!r}")
        sbatch_args[key.strip().lstrip("-")] = value.strip() if equals else ""
    return ExecutorOptions(
        executor=args.executor,
        tasks=1 if args.tasks is None else args.tasks,
        workers=args.workers,
        partition=args.partition,
        time=args.time,
        cpus_per_task=args.cpus_per_task,
        mem_per_cpu=args.mem_per_cpu,
        qos=args.qos,
        job_name=args.job_name,
        logs_dir=args.logs_dir,
        sbatch_args=sbatch_args,
        env_command=args.env_command,
    )


def run_conversion(source, args: argparse.Namespace):
    """Run the conversion the parsed arguments ask for: in this process, or as a datatrove pipeline
    (`--executor`). Returns the `ConversionReport`, or a `SlurmSubmission` for `--executor slurm`."""
    from dataset_builders.writer import convert

    options = options_from_args(args)
    executor = executor_options_from_args(args)
    if executor is None:
        return convert(source, args.out, options)
    from dataset_builders.distributed import run_pipeline

    return run_pipeline(source, args.out, options, executor)


def print_submission(submission) -> None:
    """Print what `--executor slurm` submitted and how to follow it."""
    if submission.convert_job is None and submission.aggregate_job is None:
        print(f"nothing to submit: the pipeline into {submission.out} is complete")
        return
    print(
        f"submitted: convert array job {submission.convert_job or '(all ranks already done)'}, "
        f"aggregation job {submission.aggregate_job} (runs after every rank succeeded)"
    )
    print(f"{submission.out} holds the dataset once the aggregation job ends; datatrove logs: {submission.logs}")
    print("a rank failed? run the same command again with --resume: only the unfinished ranks are submitted")


def options_from_args(args: argparse.Namespace) -> ConvertOptions:
    """Build the `ConvertOptions` for arguments parsed with `add_common_arguments`."""
    return ConvertOptions(
        repo_id=args.repo_id,
        size=args.size,
        fps=args.fps,
        limit=args.limit,
        workers=1 if args.executor or args.workers is None else args.workers,
        resume=args.resume,
        overwrite=args.overwrite,
        image_format=args.image_format,
        num_shards=args.num_shards,
        shard_index=args.shard_index,
        progress=not args.no_progress,
        items_per_part=args.items_per_part,
        push_to_hub=args.push_to_hub,
        private=args.private,
        max_frame_pixels=args.max_frame_pixels,
        max_episode_mb=args.max_episode_mb,
    )


def print_summary(report) -> None:
    """Print the end-of-conversion summary: counts, where things are, and each skipped item with its reason."""
    print(
        f"{report.source}: {report.episodes_written} episodes, {report.frames_written} frames at {report.fps} fps "
        f"from {report.items_total} work items -> {report.out} (repo_id {report.repo_id})"
    )
    if report.skipped:
        print(f"skipped {len(report.skipped)}:")
        for entry in report.skipped[:20]:
            print(f"  {entry['path']}: {entry['reason']}")
        if len(report.skipped) > 20:
            print(f"  ... and {len(report.skipped) - 20} more")
    print(f"report: {report.out}/meta/conversion_report.json")
