"""Subcommands of the `affordhub` CLI. Each module exposes `register(subparsers)`.

A command's `run` function raises `AffordhubError` for bad input; `affordhub.cli.main` turns it into one
line on stderr and exit 2. `report_error` prints such a line for the failures a command reports itself
(e.g. "no episode could be converted", exit 1).
"""

import sys


def report_error(prog: str, message: str) -> None:
    """Print `<prog>: error: <message>` on stderr, the shape argparse uses for bad arguments."""
    print(f"{prog}: error: {message}", file=sys.stderr)
