"""Table II's evaluation (position mode, 25 steps, 5 trials per test goal) + push diagnostics for a policy folder."""
import sys, json, time, numpy as np, torch
torch.set_num_threads(1)
from pathlib import Path
from affordhub.exploration.evaluation import evaluate_position_mode as _evaluate
from affordhub.policies.affordance import AffordancePolicy
import gymnasium as gym
import affordhub.sim.registration  # noqa
from affordhub.sim import env_id
policy_dir, out = sys.argv[1], Path(sys.argv[2])
t0 = time.time()
summary = _evaluate(policy_dir, out / "eval", 5, 0, 1, videos=0, progress=False, label=Path(policy_dir).parent.name)
policy = AffordancePolicy.from_pretrained(policy_dir)
rows = []
for gi in (0, 1):
    env = gym.make(env_id("push"), goal_index=gi, image_size=64, action_mode="position", max_episode_steps=25)
    for trial in range(5):
        obs, _ = env.reset(seed=500 + trial)
        sim, ep = env.unwrapped.sim, env.unwrapped.episode
        goal = torch.from_numpy(obs["goal_image"]).permute(2, 0, 1)[None].float() / 255
        min_ee, success = 1.0, False
        for _ in range(25):
            cur = torch.from_numpy(obs["pixels"]).permute(2, 0, 1)[None].float() / 255
            a = policy.select_action({"observation.image": cur, "observation.goal_image": goal})[0]
            obs, _, term, trunc, info = env.step(a.clamp(-1, 1).numpy())
            ee = sim.ee_position(); cube = sim.object_positions()[0]
            min_ee = min(min_ee, float(np.linalg.norm(ee[:2] - cube[:2])) if ee[2] < 0.06 else 1.0)
            success |= bool(info["is_success"])
            if term or trunc: break
        cube = sim.object_positions()[0]
        rows.append(dict(goal=gi, start_cm=100 * float(np.linalg.norm(ep.positions[0, :2] - ep.goal_positions[0, :2])),
                         final_cm=100 * float(np.linalg.norm(cube[:2] - ep.goal_positions[0, :2])),
                         moved_cm=100 * float(np.linalg.norm(cube[:2] - ep.positions[0, :2])),
                         min_low_ee_cube_cm=100 * min_ee, success=success))
    env.close()
diag = {k: float(np.mean([r[k] for r in rows])) for k in ("start_cm", "final_cm", "moved_cm", "min_low_ee_cube_cm", "success")}
diag["cube_moved_2cm"] = float(np.mean([r["moved_cm"] > 2 for r in rows]))
result = {"policy": policy_dir, "tasks": summary["tasks"], "overall": summary["overall"], "push_diagnostics": diag,
          "push_trials": rows, "eval_seconds": round(time.time() - t0, 1)}
(out / "result.json").write_text(json.dumps(result, indent=2))
print(json.dumps({"overall": summary["overall"], "tasks": {k: v["successes"] for k, v in summary["tasks"].items()}, "push": diag}))
