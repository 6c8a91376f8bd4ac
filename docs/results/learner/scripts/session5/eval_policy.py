"""Table II's evaluation (position mode, 25 steps, 5 trials per test goal) of a policy folder -> OUT/result.json."""
import json, os, sys, time, torch
torch.set_num_threads(1)
from pathlib import Path
from affordhub.exploration.evaluation import evaluate_position_mode
policy_dir, out = sys.argv[1], Path(sys.argv[2]); t0 = time.time()
s = evaluate_position_mode(policy_dir, out / "eval", int(os.environ.get("TRIALS", "5")), 0, 1, videos=0, progress=False, label=Path(policy_dir).parent.name)
result = {"policy": policy_dir, "tasks": {k: f"{v['successes']}/{v['episodes']}" for k, v in s["tasks"].items()},
          "overall": f"{s['overall']['successes']}/{s['overall']['episodes']}", "eval_s": round(time.time() - t0), "load": os.getloadavg()}
(out / "result.json").write_text(json.dumps(result, indent=1)); print(json.dumps(result))
