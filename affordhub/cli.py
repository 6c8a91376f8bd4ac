"""The `affordhub` command line: `affordhub <command> ...`.

Each subcommand lives in `affordhub.commands.<module>` and adds itself through `register(subparsers)`,
setting `func` (what runs) on its parser. Errors are handled here, once, for every command: an
`AffordhubError` (or one of the builtin errors a command lists in `user_errors`) becomes the one line
`affordhub <command>: error: <message>` on stderr and the exit code `exit_code` (2); any other exception is
a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from affordhub.commands import report_error
from affordhub.errors import AffordhubError
from affordhub.utils.threads import use_free_cores

COMMAND_MODULES = [
    "convert",
    "train",
    "sample",
    "simdata",
    "eval",
    "explore",
    "experiment",
    "demo",
    "metrics",
    "study",
    "app",
]


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose subparsers record their `prog`, so errors can name the command that failed."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.set_defaults(prog=self.prog)

    def error(self, message: str):
        """A bad command line is one line too: `affordhub <command>: error: <message> (see --help)`, exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every available subcommand."""
    parser = _Parser(
        prog="affordhub",
        description="Visual affordances for robot exploration: convert data, train, sample goals, evaluate.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"affordhub.commands.{name}").register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    use_free_cores()  # before any command imports torch
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except AffordhubError as error:
        report_error(args.prog, str(error))
        return error.exit_code
    except getattr(args, "user_errors", ()) as error:
        report_error(args.prog, str(error))
        return 2


if __name__ == "__main__":
    sys.exit(main())
