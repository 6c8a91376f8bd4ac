"""Sessions 11-12: gather the rows under $SCRATCH (default /work/s11; session 12 ran it with SCRATCH=/work/s12) into
OUT/summary.json and print one line per row. Rows from before session 12 have no bc_heldout_loss (an empty list).

    python summarize.py OUT_DIR ROW...     (from a code snapshot, PYTHONPATH set to it)
"""
import json, os, sys
from pathlib import Path
from affordhub.exploration.report import exploration_statistics

SCRATCH = Path(os.environ.get("SCRATCH", "/work/s11"))

def row(name):
    run = SCRATCH / name
    stats = exploration_statistics(run)
    history = [json.loads(l) for l in (run / "metrics.jsonl").read_text().splitlines()]
    config = json.loads((run / "run.json").read_text())
    result = json.loads((run / "result.json").read_text())
    timing = json.loads((run / "timing.json").read_text())
    return {"name": name, "config": config,
            "exploration": {k: v for k, v in stats.items() if not isinstance(v, (list, dict))},
            "bc_loss_per_round": [round(r["bc_loss"], 4) for r in history],
            "bc_heldout_loss_per_round": [round(r["bc_heldout_loss"], 4) for r in history if "bc_heldout_loss" in r],
            "bc_waypoint_tuples": history[-1].get("bc_waypoint_tuples"),
            "evaluation": result, "timing": timing}

def main(out, *names):
    out = Path(out); out.mkdir(parents=True, exist_ok=True)
    rows = [row(n) for n in names if (SCRATCH / n / "timing.json").is_file()]
    (out / "summary.json").write_text(json.dumps(rows, indent=1))
    for r in rows:
        e, t = r["exploration"], r["evaluation"]["tasks"]
        print(r["name"], {k: (round(v, 3) if isinstance(v, float) else v) for k, v in e.items()}, r["bc_loss_per_round"][0], r["bc_loss_per_round"][-1], r["bc_waypoint_tuples"], t, r["evaluation"]["overall"], r["timing"])

if __name__ == "__main__":
    main(*sys.argv[1:])
