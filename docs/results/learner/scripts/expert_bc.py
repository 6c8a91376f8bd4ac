"""Upper bound of head + relabelled BC: train on scripted-expert position-mode episodes (random goals, arm retreated
at the end, goal = final frame), then Table II's evaluation. Tells whether the head/BC or the exploration data is
the limit."""
import sys, json, time, types, numpy as np, torch, torch.nn.functional as F
torch.set_num_threads(1)
from pathlib import Path
import gymnasium as gym
import affordhub.sim.registration  # noqa
from affordhub.sim import env_id
from affordhub.sim.experts import make_expert
from affordhub.exploration.relabel import sample_relabelled
from affordhub.exploration.learner import use_action_head
from affordhub.policies.affordance import AffordancePolicy

head_type, per_task, updates, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), Path(sys.argv[4])
out.mkdir(parents=True, exist_ok=True)
cache = out.parent / f"expert_data_{per_task}.npz"
t0 = time.time()
if cache.is_file():
    d = np.load(cache); frames, actions, lengths = d["frames"], d["actions"], d["lengths"]
else:
    F_, A_, L_ = [], [], []
    for task in ("push", "pick_place", "stack"):
        env = gym.make(env_id(task), goal_index=None, image_size=64, action_mode="position", retreat=True, max_episode_steps=25)
        for i in range(per_task):
            obs, _ = env.reset(seed=10_000 + i)
            expert = make_expert(env.unwrapped)
            fr, ac = [obs["pixels"]], []
            for _ in range(25):
                a = np.asarray(expert.act(), np.float32)
                obs, _, term, trunc, info = env.step(a)
                ac.append(a); fr.append(obs["pixels"])
                if term or trunc: break
            F_.append(np.stack(fr)); A_.append(np.stack(ac)); L_.append(len(ac))
        env.close()
    frames, actions, lengths = np.concatenate(F_), np.concatenate(A_), np.array(L_)
    np.savez(cache, frames=frames, actions=actions, lengths=lengths)
print(f"{len(lengths)} expert episodes, {lengths.sum()} actions, data {time.time()-t0:.0f}s", flush=True)
import dataclasses, os
policy = AffordancePolicy.from_pretrained("/work/scratch_learner/encoder")
policy.config = dataclasses.replace(policy.config, action_conv_channels=int(os.environ.get("CHANNELS", "16")))
use_action_head(policy, head_type)
policy.config = dataclasses.replace(policy.config, stage="action", action_mode="position")
torch.manual_seed(0)
for m in policy.action_head.modules():
    if hasattr(m, "reset_parameters") and m is not policy.action_head: m.reset_parameters()
head = policy.action_head; head.requires_grad_(True)
frames_t = torch.from_numpy(frames).permute(0, 3, 1, 2).contiguous()
with torch.no_grad():
    codes = torch.cat([policy.encode(frames_t[i:i + 256].float() / 255) for i in range(0, len(frames_t), 256)])
actions_t = torch.from_numpy(actions); lengths_t = torch.from_numpy(lengths).long()
fo = torch.cumsum(lengths_t + 1, 0) - (lengths_t + 1); ao = torch.cumsum(lengths_t, 0) - lengths_t
vec = policy.vqvae.code_vectors
opt = torch.optim.Adam(head.parameters(), lr=float(os.environ.get("LR", "1e-3"))); g = torch.Generator().manual_seed(0)
for step in range(updates):
    e, t, gt = sample_relabelled(lengths_t, 128, "final", g)
    ci, gi = fo[e] + t, fo[e] + gt
    pred = head(frames_t[ci].float() / 255, frames_t[gi].float() / 255) if head_type == "keypoint" else head(vec(codes[ci]), vec(codes[gi]))
    loss = F.mse_loss(pred, actions_t[ao[e] + t]); opt.zero_grad(); loss.backward(); opt.step()
    if step % 100 == 0 or step == updates - 1: print(f"step {step} loss {loss.item():.4f} ({time.time()-t0:.0f}s)", flush=True)
head.eval()
from lerobot.configs.types import FeatureType, PolicyFeature
image = PolicyFeature(type=FeatureType.VISUAL, shape=(3, 64, 64))
policy.config.input_features = {"observation.image": image, "observation.goal_image": image}
policy.config.output_features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))}
policy.dataset_stats = {"action": {"min": -torch.ones(4), "max": torch.ones(4)}}
policy._processor_source = None
policy.save_pretrained(out / "policy")
print(f"trained {time.time()-t0:.0f}s", flush=True)
