"""Session 25: per row of `experiment table2` folders, its final and snapshot evaluations (successes per task) and
its BC losses and waypoint tuples per round, as JSON. Usage: summarize.py OUT.json LABEL=DIR... (rows missing from a
folder, e.g. a run stopped early, are left out)."""

import json
import sys
from pathlib import Path

TASKS = ("push", "pick_place", "stack")


def successes(eval_info: Path) -> dict:
    episodes = json.loads(eval_info.read_text())["per_episode"]
    per_task = {task: sum(e["success"] for e in episodes if e["task"] == task) for task in TASKS}
    return {"successes": sum(per_task.values()), "trials": len(episodes), "per_task": per_task}


summary = {}
for argument in sys.argv[2:]:
    label, folder = argument.split("=", 1)
    for row in sorted(p for p in (Path(folder) / "eval").iterdir() if (p / "final" / "eval_info.json").is_file()):
        if not (Path(folder) / "runs" / f"explore_{row.name}").is_dir():
            continue  # the references (scripted, random)
        metrics = [json.loads(line) for line in (Path(folder) / "runs" / f"explore_{row.name}" / "metrics.jsonl").open()]
        summary[f"{label}/{row.name}"] = {
            "final": successes(row / "final" / "eval_info.json"),
            "snapshots": {p.name: successes(p / "eval_info.json") for p in sorted(row.glob("episodes_*"))},
            "bc_loss": [round(m["bc_loss"], 4) for m in metrics],
            "bc_heldout_loss": [None if m["bc_heldout_loss"] is None else round(m["bc_heldout_loss"], 4) for m in metrics],
            "bc_waypoint_tuples": [m["bc_waypoint_tuples"] for m in metrics],
        }
Path(sys.argv[1]).write_text(json.dumps(summary, indent=1) + "\n")
for name, row in summary.items():
    print(name, row["final"]["successes"], row["final"]["per_task"], "bc", row["bc_loss"][-1], "tuples", row["bc_waypoint_tuples"][-1])
