"""Session 5: relabelled BC on scripted-expert position-mode demonstrations, then Table II's evaluation.

python bc.py OUT  with env HEAD (mlp|keypoint|keypoint_state), DEMOS (per task), UPDATES, BATCH, LR, SHIFT (px, 0 off),
CHANNELS, COSINE (1: cosine lr decay), EVAL (trials per test goal), RELABEL (final|future)."""
import dataclasses, json, os, sys, time
from pathlib import Path
import numpy as np, torch, torch.nn.functional as F
torch.set_num_threads(1)
import gymnasium as gym
import affordhub.sim.registration  # noqa
from affordhub.sim import env_id
from affordhub.sim.experts import make_expert
from affordhub.exploration.relabel import sample_relabelled
from affordhub.exploration.learner import use_action_head
from affordhub.policies.affordance import AffordancePolicy

E = os.environ.get
out = Path(sys.argv[1]); out.mkdir(parents=True, exist_ok=True)
head_type, per_task, updates = E("HEAD", "keypoint_state"), int(E("DEMOS", "50")), int(E("UPDATES", "3000"))
batch, lr, shift, channels = int(E("BATCH", "128")), float(E("LR", "1e-3")), int(E("SHIFT", "0")), int(E("CHANNELS", "16"))
cosine, trials, relabel = E("COSINE", "0") == "1", int(E("EVAL", "5")), E("RELABEL", "final")
t0 = time.time()
cache = Path(f"/work/scratch_learner2/expert_data_{per_task}.npz")
if cache.is_file():
    d = np.load(cache); frames, states, actions, lengths = d["frames"], d["states"], d["actions"], d["lengths"]
else:
    F_, S_, A_, L_, ok = [], [], [], [], 0
    for task in ("push", "pick_place", "stack"):
        env = gym.make(env_id(task), goal_index=None, image_size=64, action_mode="position", retreat=True, max_episode_steps=25)
        for i in range(per_task):
            obs, _ = env.reset(seed=10_000 + i)
            expert = make_expert(env.unwrapped)
            fr, st, ac = [obs["pixels"]], [obs["agent_pos"]], []
            for _ in range(25):
                a = np.asarray(expert.act(), np.float32)
                obs, _, term, trunc, info = env.step(a)
                ac.append(a); fr.append(obs["pixels"]); st.append(obs["agent_pos"])
                if term or trunc: break
            ok += bool(info["is_success"])
            F_.append(np.stack(fr)); S_.append(np.stack(st)); A_.append(np.stack(ac)); L_.append(len(ac))
        env.close()
    frames, states, actions, lengths = np.concatenate(F_), np.concatenate(S_), np.concatenate(A_), np.array(L_)
    np.savez(cache, frames=frames, states=states, actions=actions, lengths=lengths)
    print(f"expert success {ok}/{len(L_)}", flush=True)
keep = [i for i, name in enumerate(("push", "pick_place", "stack")) if name in E("TASKS", "push,pick_place,stack").split(",")]
if len(keep) < 3:  # episodes are stored task by task, per_task each
    lf = np.cumsum(lengths + 1) - (lengths + 1); la = np.cumsum(lengths) - lengths
    eps = [e for e in range(len(lengths)) if e // per_task in keep]
    frames = np.concatenate([frames[lf[e]:lf[e] + lengths[e] + 1] for e in eps]); states = np.concatenate([states[lf[e]:lf[e] + lengths[e] + 1] for e in eps])
    actions = np.concatenate([actions[la[e]:la[e] + lengths[e]] for e in eps]); lengths = lengths[eps]
data_s = time.time() - t0
print(f"{len(lengths)} expert episodes, {lengths.sum()} actions, data {data_s:.0f}s", flush=True)
policy = AffordancePolicy.from_pretrained("/work/scratch_learner/encoder")
policy.config = dataclasses.replace(policy.config, action_conv_channels=channels, action_modes=int(E("MODES", "1")))
policy.config = dataclasses.replace(policy.config, action_head_type="mlp")
use_action_head(policy, head_type)
policy.config = dataclasses.replace(policy.config, stage="action", action_mode="position")
torch.manual_seed(0)
for m in policy.action_head.modules():
    if hasattr(m, "reset_parameters") and m is not policy.action_head: m.reset_parameters()
head = policy.action_head; head.requires_grad_(True); head.train()
frames_t = torch.from_numpy(frames).permute(0, 3, 1, 2).contiguous()
states_t = torch.from_numpy(states).float()
if head_type == "mlp":
    with torch.no_grad():
        codes = torch.cat([policy.encode(frames_t[i:i + 256].float() / 255) for i in range(0, len(frames_t), 256)])
    vec = policy.vqvae.code_vectors
actions_t = torch.from_numpy(actions); lengths_t = torch.from_numpy(lengths).long()
fo = torch.cumsum(lengths_t + 1, 0) - (lengths_t + 1); ao = torch.cumsum(lengths_t, 0) - lengths_t
opt = torch.optim.Adam(head.parameters(), lr=lr); g = torch.Generator().manual_seed(0)
sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, updates) if cosine else None

def shifted(x, y, pad, gen):
    """The same random shift (DrQ) on o_t and o_g, per row."""
    b, _, h, w = x.shape
    both = F.pad(torch.cat([x, y], 1), (pad,) * 4, mode="replicate")
    dx = torch.randint(0, 2 * pad + 1, (b,), generator=gen); dy = torch.randint(0, 2 * pad + 1, (b,), generator=gen)
    rows = (dy[:, None] + torch.arange(h))[:, :, None].expand(b, h, w)
    cols = (dx[:, None] + torch.arange(w))[:, None, :].expand(b, h, w)
    out = both[torch.arange(b)[:, None, None], :, rows, cols].permute(0, 3, 1, 2)
    return out[:, :3], out[:, 3:]

losses = []
for step in range(updates):
    e, t, gt = sample_relabelled(lengths_t, batch, relabel, g)
    ci, gi = fo[e] + t, fo[e] + gt
    target = actions_t[ao[e] + t]
    if head_type == "mlp":
        pred = head(vec(codes[ci]), vec(codes[gi]))
    else:
        x, y = frames_t[ci].float() / 255, frames_t[gi].float() / 255
        if shift: x, y = shifted(x, y, shift, g)
        st = states_t[ci]
        if E("HFLIP", "0") == "1":  # mirror y (the overhead camera is symmetric about y = 0): images, state, action
            flip = torch.rand(len(ci), generator=g) < 0.5
            x = torch.where(flip[:, None, None, None], x.flip(-1), x); y = torch.where(flip[:, None, None, None], y.flip(-1), y)
            sign = torch.ones(len(ci), 4); sign[flip, 1] = -1
            st = st * sign; target = target * sign
        loss = head.loss(x, y, st, target) if head_type == "keypoint_state" else F.mse_loss(head(x, y), target)
    if head_type == "mlp": loss = F.mse_loss(pred, target)
    opt.zero_grad(); loss.backward(); opt.step()
    if sched: sched.step()
    losses.append(loss.item())
    if step % 500 == 0 or step == updates - 1:
        print(f"step {step} loss {np.mean(losses[-100:]):.4f} ({time.time()-t0:.0f}s)", flush=True)
train_s = time.time() - t0 - data_s
head.eval()
with torch.no_grad():  # the MSE of the action the policy would take, over every (o_t, a_t, o_T) of the data
    errs = []
    for e in range(len(lengths)):
        ci = fo[e] + torch.arange(lengths[e]); gi = torch.full_like(ci, int(fo[e] + lengths[e]))
        tgt = actions_t[ao[e] + torch.arange(lengths[e])]
        if head_type == "mlp": p_ = head(vec(codes[ci]), vec(codes[gi]))
        elif head_type == "keypoint": p_ = head(frames_t[ci].float() / 255, frames_t[gi].float() / 255)
        else: p_ = head(frames_t[ci].float() / 255, frames_t[gi].float() / 255, states_t[ci])
        errs.append(((p_ - tgt) ** 2).mean(1))
    train_mse = float(torch.cat(errs).mean())
print(f"train MSE of the chosen action (final-frame goals) {train_mse:.4f}", flush=True)
from lerobot.configs.types import FeatureType, PolicyFeature
image = PolicyFeature(type=FeatureType.VISUAL, shape=(3, 64, 64))
policy.config.input_features = {"observation.image": image, "observation.goal_image": image}
if head_type == "keypoint_state":
    policy.config.input_features["observation.state"] = PolicyFeature(type=FeatureType.STATE, shape=(4,))
policy.config.output_features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))}
policy.dataset_stats = {"action": {"min": -torch.ones(4), "max": torch.ones(4)}}
policy._processor_source = None
policy.save_pretrained(out / "policy")
print(f"trained {train_s:.0f}s", flush=True)
from affordhub.exploration.evaluation import evaluate_position_mode
t1 = time.time()
summary = evaluate_position_mode(str(out / "policy"), out / "eval", trials, 0, 1, videos=0, progress=False, label=out.name)
row = dict(name=out.name, train_tasks=E("TASKS", "push,pick_place,stack"), head=head_type, demos=int(len(lengths)), updates=updates, batch=batch, lr=lr, shift=shift,
           channels=channels, modes=int(E("MODES", "1")), hflip=E("HFLIP", "0") == "1", cosine=cosine, relabel=relabel, loss_first=float(np.mean(losses[:50])),
           loss_last=float(np.mean(losses[-100:])), train_mse=train_mse, train_s=round(train_s), eval_s=round(time.time() - t1),
           load=os.getloadavg(), tasks={k: f"{v['successes']}/{v['episodes']}" for k, v in summary["tasks"].items()},
           overall=f"{summary['overall']['successes']}/{summary['overall']['episodes']}")
(out / "row.json").write_text(json.dumps(row, indent=1))
print(json.dumps(row), flush=True)
