"""`affordhub demo`: the end-to-end demo on simulated data (see `affordhub.demo`)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers) -> None:
    """Add the `demo` subcommand."""
    parser = subparsers.add_parser(
        "demo",
        help="end to end: simulated data, sample conversions, train, imagine goals, explore, evaluate",
        description="Generate simulated data, convert sample clips of each real format, train the small "
        "affordance model, imagine goals for unseen scenes, explore with those goals to train the policy's "
        "action head, and evaluate that policy beside the scripted expert and random actions.",
    )
    parser.add_argument("--out", type=Path, default=Path("demo_out"), help="output folder (default: demo_out)")
    parser.add_argument("--quick", action="store_true", help="the same path at toy sizes (about 2 minutes)")
    parser.add_argument("--resume", action="store_true", help="continue a run in --out, reusing completed stages")
    parser.add_argument("--seed", type=int, default=0, help="seed of every stage (default: 0)")
    parser.add_argument(
        "--workers", type=int, default=2, help="worker processes for data, exploration and evaluation (default: 2)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the demo; 0 on success (an unusable --out is a DemoError, exit 2)."""
    from affordhub.demo import run_demo

    run_demo(args.out, quick=args.quick, resume=args.resume, seed=args.seed, workers=args.workers)
    return 0
