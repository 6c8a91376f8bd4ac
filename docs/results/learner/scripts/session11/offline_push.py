"""Session 11 (scratch): relabelled BC of a fresh head on an existing buffer, only on the tuples at the starts of
the goal-push chunks (recognised by their heights and closed gripper, as push_fit.py does); then Table II's
evaluation and the fit on the buffer's push chunks.  python offline_push.py RUN OUT   (UPDATES, BC_SEED env)"""
import dataclasses, json, os, subprocess, sys, time
from pathlib import Path
import numpy as np, torch
from affordhub.exploration.buffer import EpisodeRecord
from affordhub.exploration.learner import BehaviourCloning, reset_parameters, use_action_head
from affordhub.exploration.loop import hash_seed, round_generator, save_policy_folder
from affordhub.exploration.rollout import ExploreConfig
from affordhub.policies.affordance import AffordancePolicy
from affordhub.sim.experts import PUSH_HEIGHT, SAFE_HEIGHT
from affordhub.sim.scene import position_target
torch.set_num_threads(1)
SCRIPTS = Path("/work/main/docs/results/learner/scripts")

def push_starts(episode, chunk=4):
    mask = np.zeros(len(episode.actions), bool)
    for t in range(0, len(episode.actions), chunk):
        executed = episode.actions[t : t + chunk]
        heights = position_target(executed[:, :3])[:, 2]
        mask[t] = (abs(heights[0] - SAFE_HEIGHT) < 1e-4 and np.allclose(heights[1:], PUSH_HEIGHT, atol=1e-4)
                   and (executed[:, 3] == 1).all())
    return mask

def main(run, out):
    run, out = Path(run), Path(out); out.mkdir(parents=True, exist_ok=True)
    updates = int(os.environ.get("UPDATES", "3000"))
    saved = ExploreConfig(**json.loads((run / "run.json").read_text()))
    config = dataclasses.replace(saved, episodes_per_round=saved.episodes, updates_per_round=updates,
                                 seed=int(os.environ.get("BC_SEED", saved.seed)))
    started = time.time()
    policy = AffordancePolicy.from_pretrained(config.encoder)
    use_action_head(policy, config.head, config.action_chunk)
    reset_parameters(policy.action_head, hash_seed(config.seed, 7))
    bc = BehaviourCloning(policy, config.lr, config.batch_size, config.relabel)
    for p in sorted((run / "episodes").glob("episode_*.npz")):
        e = EpisodeRecord.load(p)
        if not e.metadata.get("unstable"):
            bc.add(e); bc._selected.append(torch.from_numpy(push_starts(e)))
    tuples = bc.selected_tuples
    generator = round_generator(config.seed, 0, 0)
    losses = []
    for _ in range(10):
        losses.append(bc.update(updates // 10, generator)); print("loss", losses[-1], "tuples", tuples, flush=True)
    train_s = round(time.time() - started)
    save_policy_folder(policy, out / "policy", config, [{"round": 0, "episodes": len(bc._actions), "bc_loss": losses[-1]}], len(bc._actions), {"offline_from": str(run)})
    subprocess.run([sys.executable, str(SCRIPTS / "session6" / "eval_policy.py"), str(out / "policy"), str(out)],
                   check=True, env={**os.environ, "TRIALS": "25"})
    fit = subprocess.run([sys.executable, str(SCRIPTS / "session10" / "push_fit.py"), str(run), str(out / "policy")],
                         check=True, capture_output=True, text=True)
    row = {"buffer": str(run), "tuples": tuples, "updates": updates, "bc_seed": config.seed,
           "bc_loss_per_tenth": losses, "train_s": train_s, "load": os.getloadavg(),
           "evaluation": json.loads((out / "result.json").read_text()), "fit": json.loads(fit.stdout)}
    (out / "row.json").write_text(json.dumps(row, indent=1)); print(json.dumps(row, indent=1))

if __name__ == "__main__":
    main(*sys.argv[1:])
