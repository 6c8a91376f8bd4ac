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
Writes RUN/policy (a normal policy folder: `affordhub eval --policy RUN/policy`), RUN/dataset (the episodes as a
LeRobot dataset with the goal images and per-episode provenance) and RUN/metrics.jsonl. `--resume` continues a
killed run to exactly what an uninterrupted run makes; `--workers` changes only the speed.
"""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    """Add `affordhub explore`."""
    from affordhub.exploration.relabel import BC_TUPLES
    from affordhub.exploration.rollout import GOAL_REDRAWS, ExploreConfig
    from affordhub.exploration.waypoints import WAYPOINT_TARGETS

    d = ExploreConfig(method="none", encoder="")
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
    parser.add_argument("--episodes", type=int, required=True, help="exploration episodes (the budget)")
    parser.add_argument("--out", required=True, help="run folder")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1, help="exploration processes (results do not depend on it)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    parser.add_argument(
        "--episode-steps",
        type=int,
        default=d.episode_steps,
        help=f"T, actions per episode (default: {d.episode_steps})",
    )
    parser.add_argument(
        "--episodes-per-round", type=int, default=d.episodes_per_round, help=f"K (default: {d.episodes_per_round})"
    )
    parser.add_argument(
        "--updates-per-round",
        type=int,
        default=d.updates_per_round,
        help=f"M BC updates after each K episodes (default: {d.updates_per_round})",
    )
    parser.add_argument("--batch-size", type=int, default=d.batch_size, help=f"BC batch size (default: {d.batch_size})")
    parser.add_argument("--lr", type=float, default=d.lr, help=f"BC learning rate (default: {d.lr})")
    parser.add_argument(
        "--noise-std", type=float, default=d.noise_std, help=f"exploration noise (default: {d.noise_std})"
    )
    parser.add_argument(
        "--noise-mode",
        choices=["step", "chunk"],
        default=d.noise_mode,
        help="step: a fresh noise draw for every action; chunk: one draw per planned action chunk, added to all its "
        f"waypoints (default: {d.noise_mode})",
    )
    parser.add_argument(
        "--random-waypoint-prob",
        type=float,
        default=d.random_waypoint_prob,
        metavar="EPS",
        help="probability that a planned chunk is replaced by a waypoint chunk (--waypoint-targets; epsilon-greedy "
        f"exploration; default: {d.random_waypoint_prob})",
    )
    parser.add_argument(
        "--waypoint-targets",
        choices=list(WAYPOINT_TARGETS),
        default=d.waypoint_targets,
        help="where those chunks go: uniform, one random waypoint low over the objects, gripper open or closed at "
        "random; goal, a push of the object the goal image shows moved toward where it shows it, read from the two "
        "images (a uniform waypoint when the goal shows no move; not the paper's); goal_pick, the same but a "
        "pick-and-place onto the other object when the goal shows it stacked there "
        f"(default: {d.waypoint_targets})",
    )
    parser.add_argument(
        "--relabel",
        choices=["final", "future", "next"],
        default=d.relabel,
        help="hindsight goal: the final frame (the paper's), a random later frame, or the next frame (with the spatial "
        "head: the frame after the primitive) (default: final)",
    )
    parser.add_argument(
        "--bc-tuples",
        choices=list(BC_TUPLES),
        default=d.bc_tuples,
        help="the tuples BC draws from: all transitions (the paper's); contact, those whose action chunk moved an "
        "object in the simulator (privileged hindsight; all of them until the first contact); or waypoint, the starts "
        f"of the waypoint chunks of --random-waypoint-prob (default: {d.bc_tuples})",
    )
    parser.add_argument(
        "--contact-threshold",
        type=float,
        default=d.contact_threshold,
        metavar="M",
        help="with --bc-tuples contact: an object moved more than this (m) during the chunk makes a contact "
        f"(default: {d.contact_threshold})",
    )
    parser.add_argument(
        "--contact-window",
        type=int,
        default=d.contact_window,
        metavar="N",
        help="with --bc-tuples contact: also the N transitions before each contact chunk, the approach "
        f"(default: {d.contact_window})",
    )
    parser.add_argument(
        "--bc-shift",
        type=int,
        default=d.bc_shift,
        metavar="PX",
        help="shift augmentation for pixel heads: each BC tuple's o_t and o_g shifted together by up to PX pixels "
        f"and its action targets and state by the table distance that covers (not the paper's) (default: {d.bc_shift})",
    )
    parser.add_argument(
        "--head",
        choices=["mlp", "keypoint", "keypoint_state", "spatial"],
        default=d.head,
        help="the policy's action head: mlp, the paper's (VQ code vectors -> MLP), keypoint (pixels -> "
        "spatial soft-argmax keypoints -> MLP; not in the paper) or keypoint_state (the keypoint head that also "
        "reads observation.state, the hand's position and gripper, and targets an offset from the hand) or spatial "
        "(pick and place heatmaps over o_t and o_g planning one push or pick-and-place primitive at a time; "
        "--random-waypoint-prob is then the probability of a uniformly random primitive) (default: mlp)",
    )
    parser.add_argument(
        "--action-chunk",
        type=int,
        default=d.action_chunk,
        help="actions the keypoint_state head plans at once and executes open loop before planning again, "
        f"trained on the next K actions of each episode (action chunking; default: {d.action_chunk})",
    )
    parser.add_argument(
        "--ensemble",
        type=int,
        default=d.action_ensemble,
        metavar="E",
        help="keypoint_state heads initialized independently, trained on the same batches, acting on the mean of "
        f"their chunks (a deep ensemble; not the paper's; default: {d.action_ensemble})",
    )
    parser.add_argument("--temperature", type=float, default=d.temperature, help="goal-model sampling temperature")
    parser.add_argument(
        "--heatmap-temperature",
        type=float,
        default=d.heatmap_temperature,
        help="spatial head: exploration samples each primitive from softmax(heatmap logits / this) "
        f"(default: {d.heatmap_temperature})",
    )
    parser.add_argument(
        "--goal-clearance",
        type=float,
        default=d.goal_clearance,
        metavar="M",
        help=f"ours / cvae / pix2pix: draw a goal again (up to {GOAL_REDRAWS} times) while it puts the object it "
        "moves less than M metres from another object of the first frame but not on it, where a push runs into "
        "that object's side (not the paper's; 0: off, the default)",
    )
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
    from affordhub.exploration.rollout import ExploreConfig
    from affordhub.policies.affordance import AffordanceConfig

    method, path = parse_goals(args.goals)
    encoder = args.encoder or (path if method == "ours" else "")
    if not encoder:
        raise ValueError(f"--goals {method}: pass --encoder (an affordance policy folder whose VQ-VAE encodes images)")
    try:
        image_size = AffordanceConfig.from_pretrained(encoder).image_size
    except Exception as error:  # missing folder, unreadable or foreign config: one line, not a traceback
        raise ValueError(f"--encoder {encoder}: not an affordance policy folder ({type(error).__name__})") from None
    snapshots = tuple(int(x) for x in args.snapshots.split(",") if x.strip())
    config = ExploreConfig(
        method=method,
        encoder=encoder,
        goal_model=path,
        episodes=args.episodes,
        episode_steps=args.episode_steps,
        episodes_per_round=args.episodes_per_round,
        updates_per_round=args.updates_per_round,
        batch_size=args.batch_size,
        lr=args.lr,
        noise_std=args.noise_std,
        noise_mode=args.noise_mode,
        random_waypoint_prob=args.random_waypoint_prob,
        waypoint_targets=args.waypoint_targets,
        relabel=args.relabel,
        bc_tuples=args.bc_tuples,
        contact_threshold=args.contact_threshold,
        contact_window=args.contact_window,
        bc_shift=args.bc_shift,
        head=args.head,
        action_chunk=args.action_chunk,
        action_ensemble=args.ensemble,
        seed=args.seed,
        temperature=args.temperature,
        heatmap_temperature=args.heatmap_temperature,
        goal_clearance=args.goal_clearance,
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
