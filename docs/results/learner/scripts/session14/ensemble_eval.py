"""Session 14: Table II's test goals (position mode, 25 steps, chunks replanned every `action_chunk` steps) for
several keypoint_state policy folders alone and for their ensemble (the mean of their planned chunks), on the same
trials (env seeds 0 .. TRIALS-1 per test goal).

    python ensemble_eval.py OUT.json POLICY_DIR...      (env: TRIALS=25; CANDIDATES="3;0,1,2,3": only head 3 alone
                                                         and the ensemble of heads 0-3, default every head and all)
"""
import json, os, sys, time

import gymnasium as gym
import numpy as np
import torch

import affordhub.sim.registration  # noqa: F401
from affordhub.exploration.evaluation import EVAL_EPISODE_STEPS
from affordhub.policies.affordance import AffordancePolicy
from affordhub.sim import TASK_NAMES, env_id

torch.set_num_threads(1)


def tensors(obs):
    image = torch.from_numpy(obs["pixels"]).permute(2, 0, 1)[None].float() / 255
    goal = torch.from_numpy(obs["goal_image"]).permute(2, 0, 1)[None].float() / 255
    return image, goal, torch.from_numpy(np.asarray(obs["agent_pos"], np.float32))[None]


def rollout(env, heads, seed):
    obs, _ = env.reset(seed=seed)
    planned = []
    for _ in range(EVAL_EPISODE_STEPS):
        if not planned:
            with torch.no_grad():
                chunk = torch.stack([head.chunk(*tensors(obs)) for head in heads]).mean(0)[0]
            planned = list(chunk.clamp(-1, 1).numpy())
        obs, _, terminated, truncated, info = env.step(planned.pop(0).astype(np.float32))
        if info["is_success"]:
            return True
        if terminated or truncated:
            return False
    return False


def main(out, *policy_dirs):
    trials = int(os.environ.get("TRIALS", "25"))
    heads = [AffordancePolicy.from_pretrained(d).eval().action_head for d in policy_dirs]
    candidates = {f"head{i}": [h] for i, h in enumerate(heads)} | {"ensemble": heads}
    if os.environ.get("CANDIDATES"):
        groups = [[int(i) for i in group.split(",")] for group in os.environ["CANDIDATES"].split(";")]
        candidates = {
            f"head{g[0]}" if len(g) == 1 else "ensemble" + "".join(map(str, g)): [heads[i] for i in g] for g in groups
        }
    started, result = time.time(), {"policies": list(policy_dirs), "trials": trials}
    for name, members in candidates.items():
        per_goal = {}
        for task in TASK_NAMES:
            for goal_index in (0, 1):
                env = gym.make(env_id(task), goal_index=goal_index, image_size=64, action_mode="position",
                               max_episode_steps=EVAL_EPISODE_STEPS)
                per_goal[f"{task}/{goal_index}"] = sum(rollout(env, members, s) for s in range(trials))
                env.close()
        result[name] = {"per_goal": per_goal, "overall": sum(per_goal.values())}
        print(name, per_goal, result[name]["overall"], flush=True)
    result["wall_s"] = round(time.time() - started)
    with open(out, "w") as f:
        json.dump(result, f, indent=1)


if __name__ == "__main__":
    main(*sys.argv[1:])
