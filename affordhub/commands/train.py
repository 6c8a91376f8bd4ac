"""`affordhub train vqvae|prior|cvae|pix2pix`: train the affordance model (two stages) or a baseline goal model.

    affordhub train vqvae --dataset SOURCE [SOURCE...] --preset small --steps 1500 --out RUN
    affordhub train prior --vqvae RUN --dataset SOURCE [SOURCE...] --preset small --steps 600 --out RUN2
    affordhub train cvae|pix2pix --dataset DIR [DIR...] --steps 1500 --out RUN3 [--set FIELD=VALUE ...]

A SOURCE is a LeRobot dataset folder or a Hub repo id (`--camera-key` picks its camera). `--preset` names the
model; `affordhub.training.recipes.recipe_commands("demo")` prints the runs that train the `demo` preset by its
recipe (its data, steps and pairs).

The prior run ends with the complete policy folder in RUN2/policy (AffordancePolicy.from_pretrained); a baseline
run ends with its goal model in RUN3/model (affordhub.goals.load_goal_sampler, affordhub sample --model).
Multi-GPU (affordance model): `accelerate launch -m affordhub.cli train ...`.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--dataset",
        nargs="+",
        required=True,
        metavar="SOURCE",
        help="LeRobot dataset folder(s) or Hub repo id(s) (e.g. lerobot/berkeley_autolab_ur5; the "
        "local HF cache is used first, so HF_HUB_OFFLINE=1 works for cached datasets)",
    )
    parser.add_argument(
        "--camera-key",
        default="observation.image",
        help="camera feature the pairs are cut from (default: observation.image, as in affordhub's "
        "datasets; e.g. observation.images.image for an Open-X port); frames are centre-cropped "
        "and resized to the model's size",
    )
    parser.add_argument("--revision", help="Hub revision of Hub datasets (default: v3.0, lerobot's format tag)")
    parser.add_argument("--weights", nargs="+", type=float, help="mixing weight per dataset (default: by size)")
    parser.add_argument(
        "--preset",
        default="small",
        help="the model: a preset of affordhub.policies.affordance.PRESETS, paper, small, demo or cpu (default: "
        "small); demo and cpu are the goal model of `affordhub demo` and Table II, whose recipes "
        "(affordhub.training.RECIPES) give their data and steps",
    )
    parser.add_argument("--steps", type=int, required=True, help="total optimisation steps")
    parser.add_argument("--out", required=True, help="run folder (checkpoints, metrics, policy/)")
    parser.add_argument("--batch-size", type=int, help="pairs per step (default: the preset's)")
    parser.add_argument("--lr", type=float, help="learning rate (default: the preset's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its latest checkpoint")
    parser.add_argument("--eval-every", type=int, help="held-out evaluation period in steps (default: steps/4)")
    parser.add_argument("--save-every", type=int, help="checkpoint period in steps (default: steps/4)")
    parser.add_argument("--holdout-fraction", type=float, default=0.1, help="fraction of episodes held out")
    parser.add_argument("--min-gap", type=float, default=1.0, help="goal at least this many seconds after the frame")
    parser.add_argument(
        "--max-gap", type=float, help="goal at most this many seconds after the frame (default: episode end)"
    )
    parser.add_argument(
        "--last-frame-goal",
        action="store_true",
        help="goal = the episode's last frame for every earlier frame (instead of --min-gap/--max-gap)",
    )
    parser.add_argument(
        "--first-last-goal",
        action="store_true",
        help="one pair per episode: its first frame and its last frame (the scene before and after)",
    )
    parser.add_argument(
        "--start-goal",
        type=float,
        metavar="SECONDS",
        help="pairs (a frame of the episode's first SECONDS, its last frame): the scene before the interaction "
        "and after it (0 = --first-last-goal)",
    )
    parser.add_argument("--hflip", action="store_true", help="mirror training pairs left-right with probability 1/2")
    parser.add_argument(
        "--channel-shuffle",
        action="store_true",
        help="put both frames of a training pair in one of the 6 RGB channel orders, uniformly: objects are also "
        "seen in other colours",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        dest="overrides",
        help="override one AffordanceConfig field (JSON value), e.g. --set prior_copy_current=false",
    )
    parser.add_argument("--keep-checkpoints", type=int, default=2, help="checkpoints kept (default: 2)")
    parser.add_argument("--num-workers", type=int, default=0, help="data loader workers")
    parser.add_argument("--image-size", type=int, help="override the preset's image size (e.g. 128)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def register(subparsers) -> None:
    """Add `affordhub train vqvae|prior` (the affordance model) and `affordhub train cvae|pix2pix` (baselines)."""
    parser = subparsers.add_parser(
        "train",
        help="train the affordance model (vqvae, then prior) or a baseline",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    stages = parser.add_subparsers(dest="stage", metavar="STAGE", required=True)
    vqvae = stages.add_parser("vqvae", help="stage 1: VQ-VAE on the dataset frames")
    _add_common(vqvae)
    vqvae.set_defaults(func=run, user_errors=(ValueError, FileNotFoundError))
    prior = stages.add_parser("prior", help="stage 2: Transformer prior p(goal codes | current codes)")
    prior.add_argument("--vqvae", required=True, help="VQ-VAE run folder, policy folder or Hub repo id")
    _add_common(prior)
    prior.set_defaults(func=run, user_errors=(ValueError, FileNotFoundError))
    from affordhub.baselines.train import DEFAULT_PAIRS, PAIRS

    for kind, help_text, config_name in (
        ("cvae", "baseline: conditional VAE goal model (Sohn et al. 2015)", "CVAEConfig"),
        ("pix2pix", "baseline: U-Net + PatchGAN goal model (Isola et al. 2017)", "Pix2PixConfig"),
    ):
        baseline = stages.add_parser(
            kind,
            help=help_text,
            description=f"{help_text}; trained on the affordance prior's pairs (each episode's first and last "
            "frames), mirrored left-right half of the time",
        )
        baseline.add_argument("--dataset", nargs="+", required=True, metavar="DIR", help="LeRobot dataset folder(s)")
        baseline.add_argument("--weights", nargs="+", type=float, help="mixing weight per dataset (default: by size)")
        baseline.add_argument("--steps", type=int, required=True, help="optimisation steps")
        baseline.add_argument("--out", required=True, help="run folder (model/, metrics.jsonl, preview.png)")
        baseline.add_argument("--batch-size", type=int, default=32, help="pairs per step (default: 32)")
        baseline.add_argument("--lr", type=float, help="learning rate (default: cvae 3e-4, pix2pix 2e-4)")
        baseline.add_argument("--seed", type=int, default=0)
        baseline.add_argument("--image-size", type=int, default=64, help="image side (default: 64)")
        baseline.add_argument(
            "--pairs",
            choices=list(PAIRS),
            default=DEFAULT_PAIRS,
            help=f"training pairs: first-last {PAIRS['first-last']}, as the affordance prior's recipes, or last "
            f"{PAIRS['last']} (default: {DEFAULT_PAIRS})",
        )
        baseline.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="FIELD=VALUE",
            dest="overrides",
            help=f"override one {config_name} field (JSON value), e.g. --set "
            + ("free_bits=0.5" if kind == "cvae" else "lambda_l1=10"),
        )
        baseline.add_argument("--no-progress", action="store_true", help="no progress bar")
        baseline.set_defaults(func=run_baseline, user_errors=(ValueError, FileNotFoundError))


def run_baseline(args: argparse.Namespace) -> int:
    """Train a CVAE or Pix2Pix goal model; returns the exit code."""
    from affordhub.baselines import train_goal_model
    from affordhub.baselines.train import config_class

    overrides = parse_overrides(args.overrides, config_class(args.stage))
    if (Path(args.out) / "model" / "config.json").exists():
        raise ValueError(f"{args.out}/model already exists; pick another --out")
    model_dir = train_goal_model(
        args.stage,
        args.dataset,
        args.out,
        steps=args.steps,
        batch_size=args.batch_size,
        lr=args.lr,
        seed=args.seed,
        image_size=args.image_size,
        progress=not args.no_progress,
        weights=args.weights,
        pairs=args.pairs,
        config_overrides=overrides,
    )
    print(f"trained {args.stage} for {args.steps} steps; goal model: {model_dir}")
    return 0


def parse_overrides(entries: list[str], config: type | None = None) -> dict:
    """`FIELD=VALUE` entries -> {field: value} of the dataclass `config` (default: AffordanceConfig); VALUE is read
    as JSON (numbers, true/false, lists), else a string."""
    import dataclasses
    import json

    if config is None:
        from affordhub.policies.affordance import AffordanceConfig

        config = AffordanceConfig
    known = {f.name for f in dataclasses.fields(config)}
    overrides = {}
    for entry in entries:
        name, sep, value = entry.partition("=")
        if not sep or name not in known:
            raise ValueError(
                f"--set {entry!r}: use FIELD=VALUE with a {config.__name__} field ({', '.join(sorted(known))})"
            )
        try:
            overrides[name] = json.loads(value)
        except json.JSONDecodeError:
            overrides[name] = value
    return overrides


def run(args: argparse.Namespace) -> int:
    """Run one training stage; returns the exit code."""
    from affordhub.data import PairGap
    from affordhub.training import train_prior, train_vqvae

    overrides = parse_overrides(args.overrides)
    if args.image_size:
        overrides["image_size"] = args.image_size
    if args.stage == "vqvae":
        overrides.setdefault(
            "image_key", args.camera_key
        )  # the checkpoint remembers its camera (lerobot-train reads it)
    chosen = [
        flag
        for flag, value in (
            ("--last-frame-goal", args.last_frame_goal),
            ("--first-last-goal", args.first_last_goal),
            ("--start-goal", args.start_goal is not None),
        )
        if value
    ]
    if len(chosen) > 1:
        raise ValueError(f"{' and '.join(chosen)} exclude each other")
    if args.last_frame_goal:
        gap = PairGap.last()
    elif args.first_last_goal:
        gap = PairGap.first_last()
    elif args.start_goal is not None:
        gap = PairGap.start(args.start_goal)
    else:
        gap = PairGap.seconds(args.min_gap, args.max_gap)
    dataset_kwargs = {
        "gap": gap,
        "weights": args.weights,
        "holdout_fraction": args.holdout_fraction,
        "hflip": args.hflip,
        "channel_shuffle": args.channel_shuffle,
        "camera_key": args.camera_key,
        "revision": args.revision,
    }
    common = dict(
        out_dir=args.out,
        preset=args.preset,
        steps=args.steps,
        seed=args.seed,
        batch_size=args.batch_size,
        progress=not args.no_progress,
        resume=args.resume,
        config_overrides=overrides,
        dataset_kwargs=dataset_kwargs,
        learning_rate=args.lr,
        eval_every=args.eval_every,
        save_every=args.save_every,
        num_workers=args.num_workers,
        keep_checkpoints=args.keep_checkpoints,
    )
    if args.stage == "vqvae":
        result = train_vqvae(args.dataset, **common)
    else:
        result = train_prior(args.vqvae, args.dataset, **common)
    metrics = ", ".join(f"{k} {v:.4g}" for k, v in result.metrics.items() if not k.startswith("train_"))
    print(
        f"trained {result.stage} for {result.steps} steps in {result.elapsed_s:.0f} s"
        + (f"; held-out {metrics}" if metrics else "")
    )
    print(f"policy folder: {result.policy_dir}")
    return 0
