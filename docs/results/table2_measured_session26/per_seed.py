"""Per-seed successes (of 150) of each row of a `table2_state.json`, with the explore / eval stage seconds.

    python docs/results/table2_measured_session26/per_seed.py OUT/table2_state.json
"""

import json
import sys

stages = json.load(open(sys.argv[1]))["stages"]
methods = sorted({name.split("_")[1] for name in stages if name.startswith("eval_")})
for method in methods:
    seeds = sorted(int(n.rsplit("seed", 1)[1]) for n in stages if n.startswith(f"eval_{method}_seed"))
    finals = [stages[f"eval_{method}_seed{s}"]["final"] for s in seeds]
    per_task = {t: sum(f["tasks"][t]["successes"] for f in finals) for t in finals[0]["tasks"]}
    explore = [stages[f"explore_{method}_seed{s}"]["seconds"] for s in seeds]
    evaluate = [stages[f"eval_{method}_seed{s}"]["seconds"] for s in seeds]
    print(
        f"{method:10s} per seed {', '.join(str(f['overall']['successes']) for f in finals):12s} "
        f"total {sum(f['overall']['successes'] for f in finals):3d}/{sum(f['overall']['episodes'] for f in finals)} "
        f"tasks {per_task}  explore s {explore}  eval s {evaluate}"
    )
references = stages.get("references", {})
for name in ("scripted", "random"):
    if name in references:
        print(f"{name:10s} " + ", ".join(str(v["overall"]["successes"]) for v in references[name].values()))
