"""Session 8: relabelled BC of a fresh head on an existing replay buffer, by the library's own BC
(`affordhub.exploration.learner.BehaviourCloning`), on all tuples or on the contact tuples only; then Table II's
evaluation (session 6's eval_policy.py, TRIALS per test goal) and session 7's closed-loop diagnostics -> OUT/row.json.

    python offline_bc.py RUN OUT [all|contact] [THRESHOLD_M] [WINDOW]     (from the worktree root, PYTHONPATH=$PWD)

RUN is an `affordhub explore` run folder: its run.json gives the encoder, head, chunk, batch size, lr and seed, its
episodes/ the buffer. UPDATES (6000) Adam steps from one generator (round_generator(seed, 0, 0)); the head is
initialised as `explore` initialises it (reset_parameters(head, hash_seed(seed, 7))). BC_SEED (added in session 9;
default: the run's seed, as every session 8 row used) sets that seed.
"""

import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import torch

from affordhub.exploration.buffer import EpisodeRecord
from affordhub.exploration.learner import BehaviourCloning, reset_parameters, use_action_head
from affordhub.exploration.loop import hash_seed, round_generator, save_policy_folder
from affordhub.exploration.rollout import ExploreConfig
from affordhub.policies.affordance import AffordancePolicy

torch.set_num_threads(1)
HERE = Path(__file__).parent


def main(run: str, out: str, bc_tuples: str = "all", threshold: str = "0.005", window: str = "0") -> None:
    run, out = Path(run), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    updates = int(os.environ.get("UPDATES", "6000"))
    saved = ExploreConfig(**json.loads((run / "run.json").read_text()))
    config = dataclasses.replace(
        saved, bc_tuples=bc_tuples, contact_threshold=float(threshold), contact_window=int(window),
        episodes_per_round=saved.episodes, updates_per_round=updates,
        seed=int(os.environ.get("BC_SEED", saved.seed)),
    )  # fmt: skip
    started, load_before = time.time(), os.getloadavg()
    policy = AffordancePolicy.from_pretrained(config.encoder)
    use_action_head(policy, config.head, config.action_chunk)
    reset_parameters(policy.action_head, hash_seed(config.seed, 7))
    bc = BehaviourCloning(
        policy, config.lr, config.batch_size, config.relabel, bc_tuples=config.bc_tuples,
        contact_threshold=config.contact_threshold, contact_window=config.contact_window,
    )  # fmt: skip
    episodes = [EpisodeRecord.load(p) for p in sorted((run / "episodes").glob("episode_*.npz"))]
    for episode in episodes:
        if not episode.metadata.get("unstable"):
            bc.add(episode)
    transitions = sum(len(a) for a in bc._actions)
    generator = round_generator(config.seed, 0, 0)
    losses = [bc.update(updates // 10, generator) for _ in range(10)]
    train_s = round(time.time() - started)
    history = [{"round": 0, "episodes": len(episodes), "bc_loss": losses[-1]}]
    save_policy_folder(policy, out / "policy", config, history, len(episodes), {"offline_from": str(run)})
    env = {**os.environ, "TRIALS": os.environ.get("TRIALS", "25")}
    subprocess.run([sys.executable, str(HERE.parent / "session6" / "eval_policy.py"), str(out / "policy"), str(out)],
                   check=True, env=env)  # fmt: skip
    closed = subprocess.run([sys.executable, str(HERE.parent / "session7" / "closed_loop.py"), str(out / "policy"),
                             "5"], check=True, capture_output=True, text=True)  # fmt: skip
    row = {
        "command": " ".join(["python", __file__, *sys.argv[1:]]) + f"  (UPDATES={updates} TRIALS={env['TRIALS']} BC_SEED={config.seed})",
        "buffer": str(run),
        "bc_tuples": bc_tuples,
        "contact_threshold_m": config.contact_threshold,
        "contact_window": config.contact_window,
        "episodes": len(episodes),
        "transitions": transitions,
        "contact_tuples": bc.contact_tuples if bc_tuples == "contact" else transitions,
        "episodes_with_contact": sum(bool(m.any()) for m in bc._contact) if bc_tuples == "contact" else None,
        "updates": updates,
        "bc_loss_per_600_updates": losses,
        "train_s": train_s,
        "load_before": load_before,
        "load_after_train": os.getloadavg(),
        "evaluation": json.loads((out / "result.json").read_text()),
        "closed_loop": json.loads(closed.stdout),
    }
    (out / "row.json").write_text(json.dumps(row, indent=1))
    print(json.dumps(row, indent=1))


if __name__ == "__main__":
    main(*sys.argv[1:])
