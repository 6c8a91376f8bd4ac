"""Does an expert-trained policy reproduce its own training episodes (push, random goals, the training seeds)?"""
import sys, json, numpy as np, torch
torch.set_num_threads(1)
import gymnasium as gym
import affordhub.sim.registration  # noqa
from affordhub.sim import env_id
from affordhub.policies.affordance import AffordancePolicy
policy = AffordancePolicy.from_pretrained(sys.argv[1])
env = gym.make(env_id("push"), goal_index=None, image_size=64, action_mode="position", max_episode_steps=25)
use_final = len(sys.argv) > 2
d = np.load("/work/scratch_learner/expert/expert_data_50.npz"); L = d["lengths"]; fo = np.cumsum(L + 1) - (L + 1)
succ, dist = [], []
for i in range(10):
    obs, _ = env.reset(seed=10_000 + i)
    goal_image = d["frames"][fo[i] + L[i]] if use_final else obs["goal_image"]
    if i == 0: print("first frame matches the cache:", bool((d["frames"][fo[i]] == obs["pixels"]).all()), "goal vs final frame pixels differing:", int((np.abs(d["frames"][fo[i] + L[i]].astype(int) - obs["goal_image"]).max(-1) > 30).sum()))
    goal = torch.from_numpy(np.ascontiguousarray(goal_image)).permute(2, 0, 1)[None].float() / 255
    s = False
    for _ in range(25):
        cur = torch.from_numpy(obs["pixels"]).permute(2, 0, 1)[None].float() / 255
        a = policy.select_action({"observation.image": cur, "observation.goal_image": goal})[0]
        obs, _, term, trunc, info = env.step(a.clamp(-1, 1).numpy()); s |= info["is_success"]
        if term or trunc: break
    ep = env.unwrapped.episode
    succ.append(s); dist.append(100 * float(np.linalg.norm(env.unwrapped.sim.object_positions()[0, :2] - ep.goal_positions[0, :2])))
print(json.dumps({"policy": sys.argv[1], "hindsight_goal": use_final, "train_push_success": int(sum(succ)), "of": 10, "final_cm": np.round(dist, 1).tolist()}))
