"""Session 6: relabelled BC of the keypoint_state head on scripted-expert demonstrations (demos.py), optionally with
action chunking, then Table II's evaluation (position mode, 25 steps, EVAL trials per test goal, seed 0).

python bc.py OUT  with env DATA (demos.py's npz), DEMOS (per task in DATA, default 50), TASKS, UPDATES, BATCH, LR,
CHUNK (action_chunk, default 1), EVAL (trials per test goal, default 25), SEED (initialisation and batches, default 0)."""
import dataclasses, json, os, sys, time
from pathlib import Path
import numpy as np, torch
torch.set_num_threads(1)
from affordhub.exploration.relabel import action_chunk_indices, sample_relabelled
from affordhub.exploration.learner import use_action_head
from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy

E = os.environ.get
out = Path(sys.argv[1]); out.mkdir(parents=True, exist_ok=True)
data_path, per_task, updates = E("DATA", "/work/scratch_learner6/expert_50.npz"), int(E("DEMOS", "50")), int(E("UPDATES", "6000"))
batch, lr, chunk, trials = int(E("BATCH", "128")), float(E("LR", "1e-3")), int(E("CHUNK", "1")), int(E("EVAL", "25"))
tasks, seed = E("TASKS", "push,pick_place,stack"), int(E("SEED", "0"))
t0 = time.time()
d = np.load(data_path); frames, states, actions, lengths = d["frames"], d["states"], d["actions"], d["lengths"]
keep = [i for i, name in enumerate(("push", "pick_place", "stack")) if name in tasks.split(",")]
if len(keep) < 3:  # episodes are stored task by task, per_task each
    lf = np.cumsum(lengths + 1) - (lengths + 1); la = np.cumsum(lengths) - lengths
    eps = [e for e in range(len(lengths)) if e // per_task in keep]
    frames = np.concatenate([frames[lf[e]:lf[e] + lengths[e] + 1] for e in eps]); states = np.concatenate([states[lf[e]:lf[e] + lengths[e] + 1] for e in eps])
    actions = np.concatenate([actions[la[e]:la[e] + lengths[e]] for e in eps]); lengths = lengths[eps]
print(f"{len(lengths)} expert episodes, {lengths.sum()} actions", flush=True)
# The same head as session 5's (16 channels, 16 keypoints, MLP 256 -> 64); the pixel head does not use the VQ-VAE.
policy = AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu"))
use_action_head(policy, "keypoint_state", chunk)
policy.config = dataclasses.replace(policy.config, stage="action", action_mode="position")
torch.manual_seed(seed)
for m in policy.action_head.modules():
    if hasattr(m, "reset_parameters") and m is not policy.action_head: m.reset_parameters()
head = policy.action_head; head.requires_grad_(True); head.train()
frames_t = torch.from_numpy(frames).permute(0, 3, 1, 2).contiguous()
states_t = torch.from_numpy(states).float()
actions_t = torch.from_numpy(actions); lengths_t = torch.from_numpy(lengths).long()
fo = torch.cumsum(lengths_t + 1, 0) - (lengths_t + 1); ao = torch.cumsum(lengths_t, 0) - lengths_t
opt = torch.optim.Adam(head.parameters(), lr=lr); g = torch.Generator().manual_seed(seed)
losses = []
for step in range(updates):
    e, t, gt = sample_relabelled(lengths_t, batch, "final", g)
    ci, gi = fo[e] + t, fo[e] + gt
    target = actions_t[ao[e][:, None] + action_chunk_indices(t, lengths_t[e], chunk)]
    loss = head.loss(frames_t[ci].float() / 255, frames_t[gi].float() / 255, states_t[ci], target)
    opt.zero_grad(); loss.backward(); opt.step()
    losses.append(loss.item())
    if step % 500 == 0 or step == updates - 1:
        print(f"step {step} loss {np.mean(losses[-100:]):.4f} ({time.time()-t0:.0f}s)", flush=True)
train_s = time.time() - t0
head.eval()
with torch.no_grad():  # over every (o_t, a_t, o_T) of the data: the first action's MSE and the whole chunk's
    first, whole = [], []
    for e in range(len(lengths)):
        t = torch.arange(lengths[e]); ci = fo[e] + t; gi = torch.full_like(ci, int(fo[e] + lengths[e]))
        tgt = actions_t[ao[e] + action_chunk_indices(t, torch.full_like(t, int(lengths[e])), chunk)]
        p_ = head.chunk(frames_t[ci].float() / 255, frames_t[gi].float() / 255, states_t[ci])
        first.append(((p_[:, 0] - tgt[:, 0]) ** 2).mean(1)); whole.append(((p_ - tgt) ** 2).mean((1, 2)))
    train_mse, train_mse_chunk = float(torch.cat(first).mean()), float(torch.cat(whole).mean())
print(f"train MSE of the first action {train_mse:.4f}, of the chunk {train_mse_chunk:.4f}", flush=True)
from lerobot.configs.types import FeatureType, PolicyFeature
image = PolicyFeature(type=FeatureType.VISUAL, shape=(3, 64, 64))
policy.config.input_features = {"observation.image": image, "observation.goal_image": image,
                                "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(4,))}
policy.config.output_features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))}
policy.dataset_stats = {"action": {"min": -torch.ones(4), "max": torch.ones(4)}}
policy.save_pretrained(out / "policy")
print(f"trained {train_s:.0f}s", flush=True)
from affordhub.exploration.evaluation import evaluate_position_mode
t1 = time.time(); load_train = os.getloadavg()
summary = evaluate_position_mode(str(out / "policy"), out / "eval", trials, 0, 1, videos=0, progress=False, label=out.name)
row = dict(name=out.name, data=Path(data_path).name, train_tasks=tasks, demos=int(len(lengths)), actions=int(lengths.sum()),
           updates=updates, batch=batch, lr=lr, chunk=chunk, seed=seed, loss_first=losses[0], loss_last=float(np.mean(losses[-100:])),
           train_mse=train_mse, train_mse_chunk=train_mse_chunk, train_s=round(train_s), eval_s=round(time.time() - t1),
           load_after_train=load_train, load_after_eval=os.getloadavg(), trials_per_goal=trials,
           tasks={k: f"{v['successes']}/{v['episodes']}" for k, v in summary["tasks"].items()},
           overall=f"{summary['overall']['successes']}/{summary['overall']['episodes']}")
(out / "row.json").write_text(json.dumps(row, indent=1))
print(json.dumps(row), flush=True)
