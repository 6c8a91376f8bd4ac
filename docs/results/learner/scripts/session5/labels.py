"""Label checks: (1) the stored expert actions, replayed open loop from the same seed, reproduce the stored frames
and states (o_t is the frame before a_t); (2) the eval adapter (affordhub eval's PretrainedPolicy, processors
included) gives exactly the head's output on the training inputs."""
import sys, numpy as np, torch
torch.set_num_threads(1)
from pathlib import Path
import gymnasium as gym
import affordhub.sim.registration  # noqa
from affordhub.sim import env_id
from affordhub.evaluation.policies import PretrainedPolicy
d = np.load("/work/scratch_learner2/expert_data_50.npz")
frames, states, actions, lengths = d["frames"], d["states"], d["actions"], d["lengths"]
fo = np.cumsum(lengths + 1) - (lengths + 1); ao = np.cumsum(lengths) - lengths
worst_frame, worst_state = 0, 0.0
for task_i, task in enumerate(("push", "pick_place", "stack")):
    env = gym.make(env_id(task), goal_index=None, image_size=64, action_mode="position", retreat=True, max_episode_steps=25)
    for i in range(3):
        e = task_i * 50 + i
        obs, _ = env.reset(seed=10_000 + i)
        for t in range(lengths[e]):
            worst_frame = max(worst_frame, int(np.abs(obs["pixels"].astype(int) - frames[fo[e] + t]).max()))
            worst_state = max(worst_state, float(np.abs(obs["agent_pos"] - states[fo[e] + t]).max()))
            obs, *_ = env.step(actions[ao[e] + t])
        worst_frame = max(worst_frame, int(np.abs(obs["pixels"].astype(int) - frames[fo[e] + lengths[e]]).max()))
    env.close()
print("open-loop replay: max pixel difference", worst_frame, "max state difference", worst_state)
policy_dir = Path(sys.argv[1])
adapter = PretrainedPolicy(policy_dir)
head = adapter.policy.action_head
diffs = []
for k in range(0, 300, 7):
    e = k % len(lengths); t = k % lengths[e]
    obs = {"pixels": frames[fo[e] + t], "goal_image": frames[fo[e] + lengths[e]], "agent_pos": states[fo[e] + t]}
    a = adapter.act(obs, "")
    x = torch.from_numpy(obs["pixels"]).permute(2, 0, 1)[None].float() / 255
    g = torch.from_numpy(obs["goal_image"]).permute(2, 0, 1)[None].float() / 255
    with torch.no_grad():
        direct = head(x, g, torch.from_numpy(obs["agent_pos"])[None]) if head.takes_state else head(x, g)
    diffs.append(float(np.abs(a - direct[0].numpy()).max()))
print("eval adapter vs head on training inputs: max |difference|", max(diffs), "over", len(diffs), "inputs")
