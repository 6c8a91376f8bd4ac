"""Reusable CLI wiring for every command that runs the shared writer (`convert`, `simdata`)."""

from __future__ import annotations

import argparse
from typing import Any

from affordhub.utils import options as typed_options
from dataset_builders.base import DecodeLimits, Source
from dataset_builders.writer import ConvertOptions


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
    group.add_argument("--size", type=int, default=64, help="side of the square RGB frames in pixels (default: 64, the paper's)")
    group.add_argument("--fps", type=float, default=None, help="subsample to this frame rate (default: the source's rate)")
    group.add_argument("--image-format", choices=("video", "png"), default="video", help="AV1 video (default) or lossless PNG images")
    group.add_argument("--limit", type=int, default=None, help="convert only the first N work items (videos or files)")
    group.add_argument("--workers", type=int, default=1, help="worker processes decoding and writing in parallel (default: 1)")
    group.add_argument("--items-per-part", type=int, default=200, help="work items per resumable part (default: 200)")
    group.add_argument("--num-shards", type=int, default=1, help="split the work items into K contiguous shards (one per machine)")
    group.add_argument("--shard-index", type=int, default=0, help="which shard this run converts, 0 <= I < K")
    existing = group.add_mutually_exclusive_group()
    existing.add_argument("--resume", action="store_true", help="continue an interrupted conversion into OUT")
    existing.add_argument("--overwrite", action="store_true", help="delete OUT first")
    group.add_argument("--push-to-hub", action="store_true", help="upload the result to the Hugging Face Hub as --repo-id")
    group.add_argument("--private", action="store_true", help="with --push-to-hub: create a private repo")
    group.add_argument("--no-progress", action="store_true", help="no progress bar")
    limits = parser.add_argument_group("input limits (an item over a limit is skipped with the reason)")
    limits.add_argument("--max-frame-pixels", type=int, default=DecodeLimits.max_frame_pixels, metavar="N",
                        help=f"largest width x height a frame (JPEG, PNG, video) may declare (default: {DecodeLimits.max_frame_pixels})")
    limits.add_argument("--max-episode-mb", type=int, default=DecodeLimits.max_episode_mb, metavar="MB",
                        help=f"largest decoded size of one episode's RGB frames in MiB (default: {DecodeLimits.max_episode_mb})")


def options_from_args(args: argparse.Namespace) -> ConvertOptions:
    """Build the `ConvertOptions` for arguments parsed with `add_common_arguments`."""
    return ConvertOptions(
        repo_id=args.repo_id,
        size=args.size,
        fps=args.fps,
        limit=args.limit,
        workers=args.workers,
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
