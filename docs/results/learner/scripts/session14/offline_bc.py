"""Session 14: relabelled BC of a fresh keypoint_state head on an existing exploration buffer (waypoint-chunk tuples,
final-frame goals, as the rows train), with a chosen number of action hypotheses and updates; then Table II's
evaluation (25 trials per test goal) and the fit per chunk kind (goal_push / goal_place / waypoint starts).

    python offline_bc.py RUN OUT      (env: MODES=1, UPDATES=2400, BC_SEED=run's seed, LR=run's lr, BATCH=run's)
"""
import dataclasses, json, os, subprocess, sys, time
from pathlib import Path

import numpy as np
import torch

from affordhub.exploration.buffer import EpisodeRecord
from affordhub.exploration.learner import BehaviourCloning, reset_parameters
from affordhub.exploration.loop import hash_seed, round_generator, save_policy_folder
from affordhub.exploration.rollout import ExploreConfig
from affordhub.policies.affordance import AffordancePolicy
from affordhub.policies.affordance.modeling_affordance import make_action_head

torch.set_num_threads(1)
SCRIPTS = Path(__file__).resolve().parents[1]
KINDS = ("goal_push", "goal_place", "waypoint")


def kind_masks(episode, chunk):
    """Per chunk kind, the (T,) mask of the BC tuples (chunk starts, and every `chunk` actions into a place chunk)."""
    masks = {kind: np.zeros(episode.num_actions, bool) for kind in KINDS}
    for t, kind in episode.metadata.get("chunk_starts") or []:
        if kind in masks:
            masks[kind][t] = True
    return masks


def fit_per_kind(bc, episodes, chunk, generator):
    """The head's BC loss on the given episodes' tuples of each kind (nan for a kind with none)."""
    fits = {}
    for kind in KINDS:
        probe = BehaviourCloning(bc.policy, 1.0, bc.batch_size, bc.relabel, "waypoint")
        for e in episodes:
            probe.add(e)
        probe._selected = [torch.from_numpy(kind_masks(e, chunk)[kind]) for e in episodes]
        probe._flat_codes = None
        if probe.selected_tuples == 0:
            fits[kind] = float("nan")
            continue
        with torch.no_grad():
            fits[kind] = round(sum(probe.batch_loss(generator).item() for _ in range(8)) / 8, 4)
    return fits


def main(run, out):
    run, out = Path(run), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    modes, updates = int(os.environ.get("MODES", "1")), int(os.environ.get("UPDATES", "2400"))
    saved = ExploreConfig(**json.loads((run / "run.json").read_text()))
    config = dataclasses.replace(
        saved,
        episodes_per_round=saved.episodes,
        updates_per_round=updates,
        seed=int(os.environ.get("BC_SEED", saved.seed)),
        lr=float(os.environ.get("LR", saved.lr)),
        batch_size=int(os.environ.get("BATCH", saved.batch_size)),
    )
    started = time.time()
    policy = AffordancePolicy.from_pretrained(config.encoder)
    policy.config = dataclasses.replace(
        policy.config, action_head_type=config.head, action_chunk=config.action_chunk, action_modes=modes
    )
    policy.action_head = make_action_head(policy.config).to(policy.device).eval()
    reset_parameters(policy.action_head, hash_seed(config.seed, 7))
    bc = BehaviourCloning(policy, config.lr, config.batch_size, config.relabel, "waypoint")
    episodes = [EpisodeRecord.load(p) for p in sorted((run / "episodes").glob("episode_*.npz"))]
    episodes = [e for e in episodes if not e.metadata.get("unstable")]
    heldout, train = episodes[-100:], episodes[:-100]
    for e in train:
        bc.add(e)
    counts = {kind: int(sum(kind_masks(e, config.action_chunk)[kind].sum() for e in train)) for kind in KINDS}
    print("tuples", bc.selected_tuples, counts, "load", round(time.time() - started), "s", flush=True)
    losses = []
    for tenth in range(10):
        losses.append(round(bc.update(updates // 10, round_generator(config.seed, tenth, 0)), 4))
        print("loss", losses[-1], flush=True)
    train_s = round(time.time() - started)
    fits = {
        "train": fit_per_kind(bc, train[-300:], config.action_chunk, torch.Generator().manual_seed(0)),
        "heldout": fit_per_kind(bc, heldout, config.action_chunk, torch.Generator().manual_seed(0)),
    }
    print("fit", fits, flush=True)
    save_policy_folder(
        policy, out / "policy", config, [{"round": 0, "episodes": len(train), "bc_loss": losses[-1]}], len(train),
        {"offline_from": str(run), "action_modes": modes},
    )
    subprocess.run(
        [sys.executable, str(SCRIPTS / "session6" / "eval_policy.py"), str(out / "policy"), str(out)],
        check=True, env={**os.environ, "TRIALS": "25"},
    )
    row = {
        "buffer": str(run), "modes": modes, "updates": updates, "bc_seed": config.seed, "lr": config.lr,
        "batch_size": config.batch_size, "train_episodes": len(train), "heldout_episodes": len(heldout),
        "tuples": counts, "bc_loss_per_tenth": losses, "fit": fits, "train_s": train_s, "load": os.getloadavg(),
        "evaluation": json.loads((out / "result.json").read_text()),
    }
    (out / "row.json").write_text(json.dumps(row, indent=1))
    print(json.dumps(row["evaluation"]))


if __name__ == "__main__":
    main(*sys.argv[1:])
