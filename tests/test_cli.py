"""The console script exists and lists every subcommand."""

import subprocess
import sys


def test_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "affordhub.cli", "--help"], capture_output=True, text=True, check=True)
    for name in ["convert", "train", "sample", "simdata", "eval", "demo", "metrics"]:
        assert name in out.stdout
