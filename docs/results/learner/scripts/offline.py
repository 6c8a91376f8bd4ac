"""Offline diagnosis: train a head on copied exploration episodes, probe goal dependence, evaluate push distances."""
import sys, time, glob, json, types
import numpy as np, torch, torch.nn.functional as F
torch.set_num_threads(1)
from affordhub.exploration.buffer import EpisodeRecord
from affordhub.exploration.relabel import sample_relabelled
from affordhub.policies.affordance import AffordancePolicy
from affordhub.policies.affordance.keypoint_head import KeypointActionHead
from affordhub.policies.affordance.modeling_affordance import ActionHead

head_type, relabel, steps, dirs = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4].split(",")
evals = int(sys.argv[5]) if len(sys.argv) > 5 else 3
files = sorted(f for d in dirs for f in glob.glob(f"/work/scratch_learner/eps/{d}/*.npz"))
eps = [EpisodeRecord.load(f) for f in files]
eps = [e for e in eps if not e.metadata.get("unstable")]
moved = np.mean([np.abs(e.object_positions[-1, :, :2] - e.object_positions[0, :, :2]).max() > 0.02 for e in eps])
print(f"{len(eps)} episodes, moved>2cm {moved:.2f}", flush=True)
policy = AffordancePolicy.from_pretrained("/work/scratch_learner/encoder")
cfg = policy.config
torch.manual_seed(0)
if head_type == "mlp":
    head = ActionHead(cfg)
else:
    ns = types.SimpleNamespace(action_conv_channels=32, action_keypoints=16, action_hidden_dims=[256, 64], action_dim=4)
    head = KeypointActionHead(ns)
frames = torch.from_numpy(np.concatenate([e.frames for e in eps])).permute(0, 3, 1, 2).contiguous()  # uint8
codes = torch.from_numpy(np.concatenate([e.codes for e in eps]).astype("int64"))
actions = torch.from_numpy(np.concatenate([e.actions for e in eps]))
lengths = torch.tensor([len(e.actions) for e in eps])
fo = torch.cumsum(lengths + 1, 0) - (lengths + 1)
ao = torch.cumsum(lengths, 0) - lengths
vec = policy.vqvae.code_vectors
def act(cur_idx, goal_idx):
    if head_type == "mlp":
        return head(vec(codes[cur_idx]).detach(), vec(codes[goal_idx]).detach())
    return head(frames[cur_idx].float() / 255, frames[goal_idx].float() / 255)
opt = torch.optim.Adam(head.parameters(), lr=1e-3)
g = torch.Generator().manual_seed(0)
t0 = time.time()
for step in range(steps):
    e, t, gt = sample_relabelled(lengths, 128, relabel, g)
    loss = F.mse_loss(act(fo[e] + t, fo[e] + gt), actions[ao[e] + t])
    opt.zero_grad(); loss.backward(); opt.step()
    if step % max(1, steps // 5) == 0 or step == steps - 1:
        print(f"step {step} loss {loss.item():.4f} ({time.time()-t0:.0f}s)", flush=True)
head.eval()
# goal dependence: same o_t, goals from other episodes
with torch.no_grad():
    e, t, gt = sample_relabelled(lengths, 256, relabel, torch.Generator().manual_seed(5))
    a1 = act(fo[e] + t, fo[e] + gt)
    a2 = act(fo[e] + t, fo[e.roll(1)] + lengths[e.roll(1)])
    print(f"action std over batch {a1.std(0).numpy().round(3)}; mean |a(goal)-a(other goal)| {(a1-a2).abs().mean(0).numpy().round(3)}")
# evaluation on push test goals: final distance, position mode, 25 steps
import gymnasium as gym
import affordhub.sim.registration  # noqa
from affordhub.sim import env_id
res = {}
for task in ("push",):
    for gi in (0, 1):
        env = gym.make(env_id(task), goal_index=gi, image_size=64, action_mode="position", max_episode_steps=25)
        for trial in range(evals):
            obs, info = env.reset(seed=1000 + trial)
            goal = torch.from_numpy(obs["goal_image"]).permute(2, 0, 1)[None].float() / 255
            gcodes = policy.encode(goal)
            success = False
            for _ in range(25):
                cur = torch.from_numpy(obs["pixels"]).permute(2, 0, 1)[None].float() / 255
                with torch.no_grad():
                    if head_type == "mlp":
                        a = head(vec(policy.encode(cur)), vec(gcodes))[0]
                    else:
                        a = head(cur, goal)[0]
                obs, r, term, trunc, info = env.step(a.clamp(-1, 1).numpy())
                success |= info["is_success"]
                if term or trunc: break
            sim = env.unwrapped.sim; ep = env.unwrapped.episode
            d = float(np.linalg.norm(sim.object_positions()[0, :2] - ep.goal_positions[0, :2]))
            d0 = float(np.linalg.norm(ep.positions[0, :2] - ep.goal_positions[0, :2]))
            res.setdefault("final_cm", []).append(100 * d); res.setdefault("start_cm", []).append(100 * d0); res.setdefault("succ", []).append(float(success))
        env.close()
print(json.dumps({k: np.round(v, 1).tolist() for k, v in res.items()}))
print(f"mean final {np.mean(res['final_cm']):.1f} cm vs start {np.mean(res['start_cm']):.1f} cm; total {time.time()-t0:.0f}s")
