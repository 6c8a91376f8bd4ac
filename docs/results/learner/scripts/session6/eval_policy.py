"""Table II's evaluation (position mode, 25 steps, TRIALS trials per test goal, default 25) of a policy folder -> OUT/result.json."""
import json, os, sys, time, torch
torch.set_num_threads(1)
from pathlib import Path
from affordhub.exploration.evaluation import evaluate_position_mode
policy_dir, out = sys.argv[1], Path(sys.argv[2]); t0 = time.time(); load = os.getloadavg()
s = evaluate_position_mode(policy_dir, out / "eval", int(os.environ.get("TRIALS", "25")), 0, 1, videos=0, progress=False, label=Path(policy_dir).parent.name)
info = json.loads((out / "eval" / "eval_info.json").read_text())
result = {"policy": policy_dir, "tasks": {k: f"{v['successes']}/{v['episodes']}" for k, v in s["tasks"].items()},
          "per_goal": {f"{t['task_group']}/{t['task_id']}": f"{t['aggregated']['n_successes']}/{t['aggregated']['n_episodes']}" for t in info["per_task"]},
          "overall": f"{s['overall']['successes']}/{s['overall']['episodes']}", "eval_s": round(time.time() - t0), "load_before": load, "load_after": os.getloadavg()}
(out / "result.json").write_text(json.dumps(result, indent=1)); print(json.dumps(result))
