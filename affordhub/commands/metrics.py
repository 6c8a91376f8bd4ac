"""`affordhub metrics`: goal quality of one or more goal samplers on simulator scenes with held-out objects.

    affordhub metrics --model runs/prior/policy [--model NAME=PATH ...] --scenes 24 --out metrics/
    affordhub metrics --model ours=runs/prior/policy --model random=written:random-translation --out metrics/

Each scene has the red / blue cubes that training never shows (`--scene-objects seen`: objects training shows
instead, the in-distribution reference); for each model and scene N goals are sampled
(seeded) and read back by colour: objects present in their colour, objects invented, change rate (an object
moved >= 2 cm or stacked), the shares that stack an object or move one on the table, diversity and distance to
the scene's reachable configurations; and where objects go, against the held-out pairs (the real interaction of
each scene): the energy distance between the goals' moves and the pairs', per-object rates, and a move prior's
bits per move on the pairs. The table also has a copy-the-input row and the held-out pairs' own figures.
`written:random-translation` is the control that moves one object uniformly (simulator scenes only). Writes
OUT/metrics.md, OUT/metrics.json and OUT/goals_<model>.png.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path


def register(subparsers) -> None:
    """Add `affordhub metrics`."""
    parser = subparsers.add_parser(
        "metrics",
        help="goal quality (preservation, change, diversity, plausibility)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--model",
        action="append",
        required=True,
        metavar="[NAME=]PATH",
        help="policy folder, Hub id or written:random-translation; repeat for several models "
        "(NAME defaults to the path)",
    )
    parser.add_argument("--scenes", type=int, default=24, help="number of held-out scenes (default: 24)")
    parser.add_argument("--samples", type=int, default=8, help="goals per scene (default: 8)")
    parser.add_argument("--seed", type=int, default=0, help="sampling seed (default: 0)")
    parser.add_argument("--scene-seed", type=int, default=1000, help="seed of the scenes (default: 1000)")
    parser.add_argument(
        "--scene-objects",
        choices=["held-out", "seen"],
        default="held-out",
        help="held-out: every scene has a red or blue cube, which training never shows (default); "
        "seen: objects training shows, to tell a failure to generalise from a failure on any scene",
    )
    parser.add_argument("--temperature", type=float, default=1.0)
    parser.add_argument("--top-k", type=int)
    parser.add_argument("--top-p", type=float)
    parser.add_argument(
        "--copy-bias",
        type=float,
        default=0.0,
        help="add this to the copy gate's logit when sampling (affordance priors with the copy path; "
        "< 0 copies the scene less)",
    )
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.set_defaults(func=run, user_errors=(ValueError, RuntimeError, OSError))


def parse_models(entries: list[str]) -> dict[str, str]:
    """`NAME=PATH` or `PATH` entries -> {name: path}; ValueError on a repeated name."""
    models: dict[str, str] = {}
    for entry in entries:
        name, sep, path = entry.partition("=")
        if not sep:
            name, path = entry, entry
        if not name or not path:
            raise ValueError(f"--model {entry!r}: use PATH or NAME=PATH")
        if name in models:
            raise ValueError(f"--model name {name!r} is given twice")
        models[name] = path
    return models


def run(args: argparse.Namespace) -> int:
    """Score the models and write the report; returns the exit code."""
    from affordhub.metrics.evaluate import SamplingOptions, markdown_table, run_metrics
    from affordhub.metrics.scenes import make_scenes

    if args.scenes < 1 or args.samples < 1:
        raise ValueError("--scenes and --samples must be >= 1")
    models = parse_models(args.model)
    options = SamplingOptions(
        num_samples=args.samples,
        seed=args.seed,
        temperature=args.temperature,
        top_k=args.top_k,
        top_p=args.top_p,
        copy_bias=args.copy_bias,
    )
    scenes = make_scenes(args.scenes, seed=args.scene_seed, progress=True, objects=args.scene_objects)
    command = "affordhub " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else "affordhub metrics"
    rows = run_metrics(models, scenes, options, out=args.out, command=command, progress=True)
    print(markdown_table(rows))
    print(f"-> {args.out / 'metrics.md'}, {args.out / 'metrics.json'}")
    return 0
