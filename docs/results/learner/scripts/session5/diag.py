"""Closed-loop diagnostics: run a policy folder on a task's test goal via affordhub's PretrainedPolicy adapter, with
the scripted expert queried alongside (its action at the same state); prints per step."""
import sys, numpy as np, torch
torch.set_num_threads(1)
from pathlib import Path
import gymnasium as gym
import affordhub.sim.registration  # noqa
from affordhub.sim import env_id
from affordhub.sim.experts import make_expert
from affordhub.evaluation.policies import PretrainedPolicy
pol = PretrainedPolicy(Path(sys.argv[1]))
task, gi, seed = sys.argv[2], int(sys.argv[3]), int(sys.argv[4]) if len(sys.argv) > 4 else 0
env = gym.make(env_id(task), goal_index=gi if gi >= 0 else None, image_size=64, action_mode="position", max_episode_steps=25)
obs, _ = env.reset(seed=seed); pol.reset(env, 0)
ex = make_expert(env.unwrapped); sim = env.unwrapped.sim
np.set_printoptions(precision=2, suppress=True)
print("goal", env.unwrapped.episode.goal_positions[0])
for k in range(25):
    a = pol.act(obs, ""); ae = ex.act()
    print(k, "ee", obs["agent_pos"], "pol", a, "exp", ae, ex.policy.phase, "obj", sim.object_positions()[0])
    obs, r, term, trunc, info = env.step(np.clip(a, -1, 1))
    if term or trunc: break
print("success", info["is_success"])
