"""`affordhub explore`: affordance-guided (or baseline) exploration + hindsight-relabelled behaviour cloning.

    affordhub explore --goals ours:RUN2/policy --episodes 200 --out runs/explore_ours [--seed S] [--workers N] [--resume]
    affordhub explore --goals cvae:RUN3/model --encoder RUN2/policy --episodes 200 --out runs/explore_cvae
    affordhub explore --goals oracle|none|curiosity --encoder RUN2/policy --episodes 200 --out runs/explore_oracle

Every method trains the same policy (the affordance policy's action head on its frozen VQ-VAE, `--encoder`,
default the `ours:` model; `--head keypoint` swaps the paper's head for a pixel keypoint head, `--head
keypoint_state` for the keypoint head that also reads the hand's state, observation.state; `--action-chunk K` makes
that head plan K actions at once and execute them open loop, `--ensemble E` makes it E such heads acting on the mean
of their chunks) with the same
relabelled BC, budget and exploration noise (`--noise-std`, `--noise-mode`, `--random-waypoint-prob`,
`--waypoint-targets`); only what steers the exploration differs. `--bc-tuples contact` (not the paper's) trains only on the tuples whose action chunk
moved an object (`--contact-threshold` m, from the simulator's object state: privileged hindsight), plus
`--contact-window` transitions of approach before each; `--bc-tuples waypoint` (not the paper's) only on the
starts of the waypoint chunks that `--random-waypoint-prob` put in (the exploration rule's moves, not the policy's
noisy chunks); until the buffer holds such a tuple, on all tuples. `--bc-shift PX` (pixel heads, not the paper's)
trains on batches translated on the table: o_t and o_g shifted by up to PX pixels, the targets and state with them.
`--goal-clearance M` (goal models, not the paper's) draws a goal again while it puts its object beside another.
`--learner NAME` sets all of these at once from a named recipe (`affordhub.exploration.options.LEARNERS`:
`spatial`, the default, spatial action maps that plan one push or pick-and-place primitive at a time from pick and
place heatmaps and learn them by hindsight-relabelled cross-entropy (docs/learner.md); `paper`, the paper's head and
BC; or `push-rule-ablation`, the written push rule's learner, an ablation); a flag given beside it overrides its value.
Writes RUN/policy (a normal policy folder: `affordhub eval --policy RUN/policy`), RUN/dataset (the episodes as a
LeRobot dataset with the goal images and per-episode provenance) and RUN/metrics.jsonl. `--resume` continues a
killed run to exactly what an uninterrupted run makes; `--workers` changes only the speed.
"""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    """Add `affordhub explore`."""
    from affordhub.exploration.options import LEARNERS, ExplorationSizes, LearnerOptions, learner_help
    from affordhub.utils.options import add_arguments

    parser = subparsers.add_parser(
        "explore",
        help="explore with sampled goals and train a goal-conditioned policy",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--goals",
        required=True,
        metavar="METHOD[:PATH]",
        help="ours:PATH | cvae:PATH | pix2pix:PATH (a goal model) | oracle | none | curiosity",
    )
    parser.add_argument(
        "--encoder",
        help="affordance policy folder whose VQ-VAE encodes the policy's images "
        "(default: the ours: model; required for the other methods)",
    )
    parser.add_argument("--out", required=True, help="run folder")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1, help="exploration processes (results do not depend on it)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    add_arguments(parser.add_argument_group("run sizes"), ExplorationSizes, required=("episodes",))
    learner = parser.add_argument_group("learner")
    learner.add_argument("--learner", choices=list(LEARNERS), default="spatial", metavar="NAME", help=learner_help())
    add_arguments(learner, LearnerOptions, preset="--learner")
    parser.add_argument("--temperature", type=float, default=1.0, help="goal-model sampling temperature")
    parser.add_argument(
        "--snapshots", default="", help="comma-separated episode counts at which to save policy snapshots"
    )
    parser.add_argument("--no-dataset", action="store_true", help="do not write RUN/dataset")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run, user_errors=(ValueError, FileNotFoundError))


def parse_goals(goals: str) -> tuple[str, str]:
    """`ours:PATH` -> ("ours", "PATH"); `oracle` -> ("oracle", ""). ValueError for anything else."""
    from affordhub.exploration.rollout import GOAL_MODEL_METHODS, METHODS

    method, _, path = goals.partition(":")
    if method not in METHODS:
        raise ValueError(f"--goals {goals!r}: the method must be one of {', '.join(METHODS)}")
    if method in GOAL_MODEL_METHODS and not path:
        raise ValueError(f"--goals {method} needs a goal model: {method}:PATH")
    if method not in GOAL_MODEL_METHODS and path:
        raise ValueError(f"--goals {method} takes no path")
    return method, path


def run(args: argparse.Namespace) -> int:
    """Run the exploration; returns the exit code (errors are reported by `affordhub.cli`)."""
    from affordhub.exploration.loop import explore
    from affordhub.exploration.options import LEARNERS, ExplorationSizes, LearnerOptions
    from affordhub.exploration.rollout import ExploreConfig
    from affordhub.policies.affordance import AffordanceConfig
    from affordhub.utils.options import from_arguments

    method, path = parse_goals(args.goals)
    encoder = args.encoder or (path if method == "ours" else "")
    if not encoder:
        raise ValueError(f"--goals {method}: pass --encoder (an affordance policy folder whose VQ-VAE encodes images)")
    try:
        image_size = AffordanceConfig.from_pretrained(encoder).image_size
    except Exception as error:  # missing folder, unreadable or foreign config: one line, not a traceback
        raise ValueError(f"--encoder {encoder}: not an affordance policy folder ({type(error).__name__})") from None
    snapshots = tuple(int(x) for x in args.snapshots.split(",") if x.strip())
    config = ExploreConfig.of(
        from_arguments(ExplorationSizes, args),
        from_arguments(LearnerOptions, args, base=LEARNERS[args.learner]),
        method=method,
        encoder=encoder,
        goal_model=path,
        seed=args.seed,
        temperature=args.temperature,
        image_size=image_size,
    )
    result = explore(
        config,
        args.out,
        workers=args.workers,
        resume=args.resume,
        progress=not args.no_progress,
        snapshot_episodes=snapshots,
    )
    if not args.no_dataset:
        from affordhub.exploration.dataset import export_dataset

        report = export_dataset(args.out, workers=1, progress=not args.no_progress)
        print(f"dataset: {report.episodes_written} episodes, {report.frames_written} frames -> {args.out}/dataset")
    last = result.history[-1] if result.history else {}
    print(
        f"explored {config.episodes} episodes ({method}) in {result.elapsed_s:.0f} s; final BC loss "
        f"{last.get('bc_loss', float('nan')):.4g}"
    )
    print(f"policy folder: {result.policy_dir}  (affordhub eval --policy {result.policy_dir})")
    return 0
