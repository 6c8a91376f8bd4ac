"""Session 11 (scratch): the exploration rule's goal push (`waypoints.goal_push`, `goal_push_chunk`), executed
alone as a policy on Table II's test goals (position mode, 25 steps, TRIALS per goal): the score a policy that
imitated the rule perfectly would get.   python rule_policy.py [TRIALS]  -> JSON"""
import json, sys, time
import gymnasium as gym
import numpy as np
import affordhub.sim.registration  # noqa: F401
from affordhub.exploration.evaluation import EVAL_EPISODE_STEPS
from affordhub.exploration.waypoints import current_position, goal_place_chunk, goal_push, goal_push_chunk, stack_base
from affordhub.sim import TASK_NAMES, env_id

def main(trials="10", targets="goal"):
    started, result = time.time(), {}
    for task in TASK_NAMES:
        for goal_index in (0, 1):
            env = gym.make(env_id(task), goal_index=goal_index, image_size=64, action_mode="position",
                           max_episode_steps=EVAL_EPISODE_STEPS)
            wins = read = 0
            for trial in range(int(trials)):
                obs, _ = env.reset(seed=trial)
                push = goal_push(obs["pixels"], obs["goal_image"])
                read += push is not None
                base = stack_base(obs["pixels"], push) if push is not None and targets == "goal_pick" else None
                rng, planned, xy, success = np.random.default_rng(trial), [], None if push is None else push.start_xy, False
                for _ in range(EVAL_EPISODE_STEPS):
                    if push is None:
                        break
                    if not planned:
                        xy = current_position(obs["pixels"], push, xy)
                        planned = goal_place_chunk(xy, base) if base is not None else goal_push_chunk(rng, push, xy, 4)
                    obs, _, terminated, truncated, info = env.step(planned.pop(0).astype(np.float32))
                    success = bool(info["is_success"])
                    if terminated or truncated:
                        break
                wins += success
            result[f"{task}/{goal_index}"] = {"successes": wins, "trials": int(trials), "goal_read": read}
            env.close()
    result["targets"] = targets
    result["wall_s"] = round(time.time() - started)
    print(json.dumps(result))

if __name__ == "__main__":
    main(*sys.argv[1:])
