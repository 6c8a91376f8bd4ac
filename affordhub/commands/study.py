"""`affordhub study create / serve / report`: the paper's perceptual study (Table I) as a web app.

    affordhub study create --models ours=runs/prior/policy copy=copy --sim-scenes 12 --questions 40 --out STUDY
    affordhub study serve STUDY [--host 127.0.0.1] [--port 8000]     # workers open /study?worker=ID
        [--completion-url 'https://app.prolific.com/submissions/complete?cc={code}']
    affordhub study report STUDY [--min-answers N]                   # STUDY/report.md + report.json

`create` samples every goal once (PNG) so every worker sees the same questions; `serve` stores each answer in
STUDY/answers.sqlite before acknowledging it; the same server has the "try the model" page at /app. A worker
who answered every question sees a completion code (and is sent to `--completion-url`, if given); `report`
lists the codes.
"""

from __future__ import annotations

import argparse
import math
import sys
from urllib.parse import urlsplit

MAX_QUESTIONS = 10_000
MAX_SIM_SCENES = 1_000
MAX_IMAGE_SIZE = 1024
MAX_SECONDS = 600.0


def register(subparsers) -> None:
    """Add `affordhub study` with its create / serve / report subcommands."""
    parser = subparsers.add_parser(
        "study",
        help="perceptual study: create, serve, report (Table I)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="study_command", metavar="SUBCOMMAND", required=True)

    create = commands.add_parser(
        "create",
        help="sample the goals of a pairwise study into a folder",
        description="Build a pairwise study: each question is a scene and two goals from two "
        "different models, left/right randomized and recorded.",
    )
    create.add_argument(
        "--models",
        nargs="+",
        required=True,
        metavar="NAME=PATH",
        help="models to compare: NAME=policy folder / Hub repo id (HF cache offline), or NAME=copy "
        "(the input itself, a reference)",
    )
    scenes = create.add_mutually_exclusive_group(required=True)
    scenes.add_argument("--scenes", metavar="DIR", help="folder of scene images (centre-cropped and resized)")
    scenes.add_argument(
        "--sim-scenes", type=int, metavar="N", help="N scenes rendered from the simulator's evaluation scenes"
    )
    create.add_argument("--questions", type=int, required=True, metavar="Q", help="number of model-pair questions")
    create.add_argument(
        "--attention-checks",
        type=int,
        default=0,
        metavar="K",
        help="extra questions showing a model goal against pure noise (default: 0)",
    )
    create.add_argument(
        "--image-size", type=int, help="scene size (default: the largest model input size, 64 when only `copy`)"
    )
    create.add_argument("--display-seconds", type=float, default=3.0, help="how long the two goals show (default: 3)")
    create.add_argument(
        "--initial-seconds",
        type=float,
        default=1.0,
        help="how long the scene shows alone before the goals (default: 1)",
    )
    create.add_argument("--temperature", type=float, default=1.0)
    create.add_argument("--seed", type=int, default=0)
    create.add_argument("--instructions", help="replace the default instructions text")
    create.add_argument("--out", required=True, metavar="STUDY", help="new study folder")
    create.set_defaults(func=run_create, user_errors=(ValueError, OSError))

    serve = commands.add_parser("serve", help="serve a study (and the 'try the model' page at /app)")
    serve.add_argument("study", metavar="STUDY")
    serve.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default: 127.0.0.1; 0.0.0.0 for a lab network)"
    )
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument(
        "--completion-url",
        metavar="URL",
        help="send a worker who answered every question to this http(s) URL (a crowd platform's completion "
        "link); {code} and {worker} are replaced by their completion code and worker id",
    )
    serve.add_argument(
        "--no-app",
        action="store_true",
        help="leave out the 'try the model' page (e.g. when the study is open to a crowd)",
    )
    serve.set_defaults(func=run_serve, user_errors=(ValueError, OSError))

    report = commands.add_parser("report", help="preference of each model over each other, as markdown + JSON")
    report.add_argument("study", metavar="STUDY")
    report.add_argument("--out", metavar="DIR", help="where to write report.md and report.json (default: STUDY)")
    report.add_argument(
        "--min-attention",
        type=float,
        default=1.0,
        help="keep workers passing at least this fraction of the attention checks (default: 1.0)",
    )
    report.add_argument(
        "--min-answers",
        type=int,
        metavar="N",
        help="keep workers who answered at least N questions (default: every question of the study)",
    )
    report.set_defaults(func=run_report, user_errors=(ValueError, OSError))


def check_bounds(bounds: list[tuple[str, float | None, float, float]]) -> None:
    """Raise ValueError for the first (option, value, low, high) whose value is given and is not a finite number
    in [low, high]."""
    for name, value, low, high in bounds:
        if value is not None and not (math.isfinite(value) and low <= value <= high):
            raise ValueError(f"{name} must be a number in [{low}, {high}], got {value}")


def check_create_args(args: argparse.Namespace) -> None:
    """Raise ValueError for a count, size or time that is not a finite number in its range."""
    check_bounds(
        [
            ("--questions", args.questions, 1, MAX_QUESTIONS),
            ("--attention-checks", args.attention_checks, 0, MAX_QUESTIONS),
            ("--sim-scenes", args.sim_scenes, 1, MAX_SIM_SCENES),
            ("--image-size", args.image_size, 8, MAX_IMAGE_SIZE),
            ("--display-seconds", args.display_seconds, 0, MAX_SECONDS),
            ("--initial-seconds", args.initial_seconds, 0, MAX_SECONDS),
        ]
    )


def check_completion_url(url: str | None) -> None:
    """Raise ValueError unless `url` is None or an absolute http(s) URL."""
    if url is not None:
        parts = urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.netloc:
            raise ValueError(f"--completion-url must be an absolute http(s) URL, got {url[:80]!r}")


def run_create(args: argparse.Namespace) -> int:
    """Build the study folder; returns the exit code."""
    from tqdm import tqdm

    from affordhub.study.create import StudyPlan, create_study, default_image_size, load_models
    from affordhub.study.manifest import DEFAULT_INSTRUCTIONS
    from affordhub.study.models import parse_model_specs
    from affordhub.study.scenes import folder_scenes, simulator_scenes

    check_create_args(args)
    specs = parse_model_specs(args.models)
    models = load_models(specs)
    size = args.image_size or default_image_size(models)
    scenes = folder_scenes(args.scenes, size) if args.scenes else simulator_scenes(args.sim_scenes, size, args.seed)
    plan = StudyPlan(
        models=specs,
        scenes=scenes,
        questions=args.questions,
        image_size=size,
        attention_checks=args.attention_checks,
        seed=args.seed,
        temperature=args.temperature,
        initial_seconds=args.initial_seconds,
        display_seconds=args.display_seconds,
        instructions=args.instructions or DEFAULT_INSTRUCTIONS,
        command=sys.argv[1:],
    )
    out = create_study(plan, args.out, models, progress=tqdm)
    print(
        f"study with {args.questions} questions + {args.attention_checks} attention checks on {len(scenes)} scenes "
        f"({', '.join(s.name for s in specs)}) -> {out}\n"
        f"serve it with: affordhub study serve {out}"
    )
    return 0


def run_serve(args: argparse.Namespace) -> int:
    """Serve the study until interrupted; returns the exit code."""
    import uvicorn

    from affordhub.study.manifest import Study
    from affordhub.study.server import create_app

    check_completion_url(args.completion_url)
    study = Study.open(args.study)
    app = create_app(study, with_app=not args.no_app, completion_url=args.completion_url)
    base = f"http://{args.host}:{args.port}"
    print(
        f"study {study.root}: {len(study.questions)} questions, answers in {study.answers_path}\n"
        f"  workers: {base}/study?worker=WORKER_ID" + ("" if args.no_app else f"\n  try the model: {base}/app"),
        flush=True,
    )
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
    return 0


def run_report(args: argparse.Namespace) -> int:
    """Write report.md and report.json; returns the exit code."""
    from affordhub.study.manifest import Study
    from affordhub.study.report import write_report

    if not 0 <= args.min_attention <= 1:
        raise ValueError(f"--min-attention must be in [0, 1], got {args.min_attention}")
    study = Study.open(args.study)
    markdown, json_path, _ = write_report(study, args.out, args.min_attention, args.min_answers)
    print(markdown.read_text())
    print(f"-> {markdown} and {json_path}")
    return 0
