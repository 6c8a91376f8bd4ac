"""Session 14: a policy's first planned chunk against the exploration rule's goal push chunk (table metres) on the push and
pick-and-place test goals, two trials each.   python diag_push.py POLICY_DIR"""
import sys, json, numpy as np, torch, gymnasium as gym
import affordhub.sim.registration  # noqa
from affordhub.exploration.evaluation import EVAL_EPISODE_STEPS
from affordhub.exploration.waypoints import goal_push, goal_push_chunk, stack_base, goal_place_chunk
from affordhub.policies.affordance import AffordancePolicy
from affordhub.sim import env_id
from affordhub.sim.scene import position_target
torch.set_num_threads(1)
policy = AffordancePolicy.from_pretrained(sys.argv[1]); policy.eval()
head = policy.action_head
np.set_printoptions(precision=3, suppress=True)
for task, gi in [("push", 0), ("push", 1), ("pick_place", 0), ("pick_place", 1)]:
    env = gym.make(env_id(task), goal_index=gi, image_size=64, action_mode="position", max_episode_steps=EVAL_EPISODE_STEPS)
    for trial in range(2):
        obs, _ = env.reset(seed=trial)
        push = goal_push(obs["pixels"], obs["goal_image"])
        rule = np.array(goal_push_chunk(np.random.default_rng(0), push, push.start_xy, 4))
        cur = torch.from_numpy(obs["pixels"]).permute(2, 0, 1)[None].float() / 255
        goal = torch.from_numpy(obs["goal_image"]).permute(2, 0, 1)[None].float() / 255
        state = torch.from_numpy(np.asarray(obs["agent_pos"], np.float32))[None]
        with torch.no_grad():
            chunk = head.chunk(cur, goal, state)[0].numpy()
        print(task, gi, trial, "start", push.start_xy, "goal", push.goal_xy)
        print("  rule  ", position_target(rule[:, :3])[:, :3].round(3).tolist(), rule[:, 3].tolist())
        print("  policy", position_target(chunk[:, :3])[:, :3].round(3).tolist(), chunk[:, 3].round(2).tolist())
    env.close()
