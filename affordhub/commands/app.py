"""`affordhub app`: the "try the model" page on its own (it is also at /app of `affordhub study serve`).

    affordhub app --models ours=runs/prior/policy copy=copy [--scenes DIR | --sim-scenes N] [--port 8000]

Pick a scene or upload an image, choose a model, and see N seeded imagined goals (the grid `affordhub sample`
makes), in the browser. Nothing is loaded from the internet.
"""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    """Add `affordhub app`."""
    parser = subparsers.add_parser(
        "app",
        help="web page to try goal models on a picked or uploaded image",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--models",
        nargs="+",
        required=True,
        metavar="NAME=PATH",
        help="NAME=policy folder / Hub repo id (HF cache offline), or NAME=copy",
    )
    scenes = parser.add_mutually_exclusive_group()
    scenes.add_argument("--scenes", metavar="DIR", help="folder of scene images to pick from")
    scenes.add_argument("--sim-scenes", type=int, metavar="N", help="N simulator evaluation scenes to pick from")
    parser.add_argument("--image-size", type=int, default=64, help="size the picker shows scenes at (default: 64)")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000)
    parser.set_defaults(func=run, user_errors=(ValueError, OSError))


def run(args: argparse.Namespace) -> int:
    """Serve the page until interrupted; returns the exit code."""
    import uvicorn

    from affordhub.commands.study import MAX_IMAGE_SIZE, MAX_SIM_SCENES, check_bounds
    from affordhub.study.models import parse_model_specs
    from affordhub.study.scenes import folder_scenes, simulator_scenes
    from affordhub.study.server import create_app

    check_bounds(
        [("--image-size", args.image_size, 8, MAX_IMAGE_SIZE), ("--sim-scenes", args.sim_scenes, 1, MAX_SIM_SCENES)]
    )
    specs = parse_model_specs(args.models)
    scenes = []
    if args.scenes:
        scenes = folder_scenes(args.scenes, args.image_size)
    elif args.sim_scenes:
        scenes = simulator_scenes(args.sim_scenes, args.image_size)
    app = create_app(app_models=specs, app_scenes=scenes)
    print(f"try the model: http://{args.host}:{args.port}/app", flush=True)
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
    return 0
