"""The `affordhub` command line: `affordhub <command> ...`.

Each subcommand lives in `affordhub.commands.<module>` and adds itself through `register(subparsers)`;
heavy imports (torch, lerobot, mujoco) happen inside the command functions so `--help` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMAND_MODULES = ["convert", "train", "sample", "simdata", "eval", "demo", "metrics"]


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="affordhub",
        description="Visual affordances for robot exploration: convert data, train, sample goals, evaluate.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"affordhub.commands.{name}").register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
