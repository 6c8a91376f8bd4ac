"""`affordhub experiment table2`: the paper's Table II in the simulator, end to end.

    affordhub experiment table2 --out DIR [--budget small|full] [--seeds 3] [--workers 2] [--rows-at-once K]
                                [--resume]
                                [--episodes N] [--episodes-per-round K] [--updates-per-round M]
                                [--model RUN2/policy] [--cvae RUN3/model] [--pix2pix RUN4/model]
                                [--relabel final|future] [--head mlp|keypoint|keypoint_state] [--action-chunk K]
                                [--ensemble E]
                                [--noise-std S] [--noise-mode step|chunk] [--random-waypoint-prob EPS]
                                [--waypoint-targets uniform|goal|goal_pick]
                                [--bc-tuples all|contact|waypoint] [--contact-threshold M] [--contact-window N]
                                [--bc-shift PX] [--goal-clearance M] [--no-datasets]

Trains the goal models on simulated passive data (or takes the given ones), explores and trains one policy per
method and seed, evaluates each on the test goals of push / pick_place / stack, and writes DIR/table2.md,
DIR/table2.json, DIR/learning_curves.png, DIR/goals/*.png, DIR/videos/ and each row's exploration as a LeRobot dataset
(DIR/runs/explore_<method>_seed<seed>/dataset; not with --no-datasets). `--budget small` is sized for about
15 minutes on a 2-core machine, `full` for about 2 hours; `toy` is the test suite's. The head, the action chunk,
the ensemble, the exploration noise and the BC tuples apply identically to every method (see `affordhub explore --help`);
`--goal-clearance` to every method that samples goals from a goal model (ours, CVAE, Pix2Pix).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path


def register(subparsers) -> None:
    """Add `affordhub experiment table2`."""
    from affordhub.experiments.table2 import BUDGETS
    from affordhub.exploration.relabel import BC_TUPLES
    from affordhub.exploration.rollout import GOAL_REDRAWS, ExploreConfig
    from affordhub.exploration.waypoints import WAYPOINT_TARGETS

    d = ExploreConfig(method="none", encoder="")
    parser = subparsers.add_parser(
        "experiment",
        help="run a paper experiment end to end (table2)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    experiments = parser.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)
    table2 = experiments.add_parser(
        "table2",
        help="Table II: goal-reaching success after exploration, per method",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    table2.add_argument("--out", required=True, help="output folder")
    table2.add_argument(
        "--budget",
        choices=["small", "full", "toy"],
        default="small",
        help="experiment size (default: small; toy: for tests)",
    )
    table2.add_argument("--seeds", type=int, help="seeds per method (default: the budget's: small 1, full 3)")
    table2.add_argument("--workers", type=int, default=2, help="processes for exploration, evaluation and data")
    table2.add_argument(
        "--rows-at-once",
        type=int,
        metavar="K",
        help="rows (method and seed) explored and evaluated side by side, each with WORKERS // K processes; the "
        "results do not depend on it (default: --workers; 1: one row at a time with all the workers)",
    )
    table2.add_argument("--resume", action="store_true", help="continue an interrupted experiment in --out")
    table2.add_argument("--model", help="use this affordance policy (goals + encoder) instead of training one")
    table2.add_argument("--cvae", help="use this CVAE goal model instead of training one")
    table2.add_argument("--pix2pix", help="use this Pix2Pix goal model instead of training one")
    table2.add_argument(
        "--methods",
        default="ours,cvae,pix2pix,curiosity,oracle,none",
        help="comma-separated rows to run (default: all six)",
    )
    for option, field, meaning in (
        ("--episodes", "explore_episodes", "exploration episodes per method and seed"),
        ("--episodes-per-round", "episodes_per_round", "episodes explored between two rounds of BC updates"),
        ("--updates-per-round", "updates_per_round", "BC updates after every round"),
    ):
        table2.add_argument(
            option,
            type=int,
            metavar="N",
            help=f"{meaning} (default: the budget's: "
            + ", ".join(f"{name} {getattr(BUDGETS[name], field)}" for name in ("small", "full"))
            + ")",
        )
    table2.add_argument(
        "--relabel",
        choices=["final", "future", "next"],
        default="final",
        help="hindsight goal for BC: the final frame (the paper's), a random later frame or the next frame",
    )
    table2.add_argument(
        "--head",
        choices=["mlp", "keypoint", "keypoint_state", "spatial"],
        default="mlp",
        help="every method's action head: mlp (the paper's), keypoint (pixels -> keypoints -> MLP) or "
        "keypoint_state (the keypoint head with the hand's state, observation.state)",
    )
    table2.add_argument(
        "--action-chunk",
        type=int,
        default=d.action_chunk,
        help="actions the keypoint_state head plans at once and executes open loop (every method; "
        f"default: {d.action_chunk})",
    )
    table2.add_argument(
        "--ensemble",
        type=int,
        default=d.action_ensemble,
        metavar="E",
        help="keypoint_state heads trained together, acting on the mean of their chunks (every method; "
        f"default: {d.action_ensemble})",
    )
    table2.add_argument(
        "--noise-std",
        type=float,
        default=d.noise_std,
        help=f"every method's exploration noise std (default: {d.noise_std})",
    )
    table2.add_argument(
        "--noise-mode",
        choices=["step", "chunk"],
        default=d.noise_mode,
        help=f"every method's noise: a fresh draw per action (step) or one per planned chunk (default: {d.noise_mode})",
    )
    table2.add_argument(
        "--random-waypoint-prob",
        type=float,
        default=0.0,
        metavar="EPS",
        help="every method's probability that a planned chunk becomes a waypoint chunk (default: 0)",
    )
    table2.add_argument(
        "--waypoint-targets",
        choices=list(WAYPOINT_TARGETS),
        default=d.waypoint_targets,
        help="every method's waypoint chunks: a uniform random waypoint over the objects, a push of the object its "
        "goal image shows moved (goal), or that push and a pick-and-place onto the other object for goals that show "
        f"a stack (goal_pick) (not the paper's) (default: {d.waypoint_targets})",
    )
    table2.add_argument(
        "--bc-tuples",
        choices=list(BC_TUPLES),
        default=d.bc_tuples,
        help="every method's BC tuples: all transitions (the paper's); contact, those whose chunk moved an object "
        "in the simulator (privileged hindsight); or waypoint, the starts of the waypoint chunks of "
        f"--random-waypoint-prob (default: {d.bc_tuples})",
    )
    table2.add_argument(
        "--contact-threshold",
        type=float,
        default=d.contact_threshold,
        metavar="M",
        help=f"with --bc-tuples contact: object motion (m) that makes a contact (default: {d.contact_threshold})",
    )
    table2.add_argument(
        "--contact-window",
        type=int,
        default=d.contact_window,
        metavar="N",
        help=f"with --bc-tuples contact: transitions of approach kept before a contact (default: {d.contact_window})",
    )
    table2.add_argument(
        "--bc-shift",
        type=int,
        default=d.bc_shift,
        metavar="PX",
        help="every method's shift augmentation (pixel heads): BC tuples translated on the table by up to PX pixels, "
        f"images, targets and state together (not the paper's) (default: {d.bc_shift})",
    )
    table2.add_argument(
        "--goal-clearance",
        type=float,
        default=d.goal_clearance,
        metavar="M",
        help=f"ours, cvae and pix2pix alike: draw a goal again (up to {GOAL_REDRAWS} times) while it puts the object "
        "it moves less than M metres from another object of the first frame but not on it (not the paper's; 0: off, "
        "the default)",
    )
    table2.add_argument(
        "--no-datasets",
        action="store_true",
        help="do not export each row's exploration as a LeRobot dataset (RUN/dataset), about a quarter of a row's "
        "exploration time; the table does not depend on it",
    )
    table2.add_argument("--no-progress", action="store_true", help="no progress bars")
    table2.set_defaults(func=run, user_errors=(ValueError, FileNotFoundError))


def run(args: argparse.Namespace) -> int:
    """Run the experiment; returns the exit code (errors are reported by `affordhub.cli`)."""
    from affordhub.experiments import run_table2

    command = "affordhub " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if "experiment" in sys.argv[1:3] else ""
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    document = run_table2(
        args.out,
        budget=args.budget,
        seeds=args.seeds,
        workers=args.workers,
        resume=args.resume,
        model=args.model,
        cvae=args.cvae,
        pix2pix=args.pix2pix,
        methods=methods,
        episodes=args.episodes,
        episodes_per_round=args.episodes_per_round,
        updates_per_round=args.updates_per_round,
        relabel=args.relabel,
        head=args.head,
        action_chunk=args.action_chunk,
        action_ensemble=args.ensemble,
        noise_std=args.noise_std,
        noise_mode=args.noise_mode,
        random_waypoint_prob=args.random_waypoint_prob,
        waypoint_targets=args.waypoint_targets,
        bc_tuples=args.bc_tuples,
        contact_threshold=args.contact_threshold,
        contact_window=args.contact_window,
        bc_shift=args.bc_shift,
        goal_clearance=args.goal_clearance,
        rows_at_once=args.rows_at_once,
        datasets=not args.no_datasets,
        progress=not args.no_progress,
        command=command,
    )
    print(Path(args.out, "table2.md").read_text())
    print(f"total stage time {document['total_stage_seconds'] / 60:.1f} min; outputs in {args.out}/")
    return 0
