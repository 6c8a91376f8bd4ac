"""Session 16: summary.json for a set of row folders (the fields of session 15's summary.json: the run's config,
exploration statistics from the true simulator state, BC and held-out BC loss per round, the evaluation, timing),
and a copy of each row's small files (no episodes, no weights) under OUT/rows/NAME/.

    python summarize.py OUT RUN...
"""

import json
import shutil
import sys
from pathlib import Path

from affordhub.exploration.report import exploration_statistics

out = Path(sys.argv[1])
rows = []
for run in map(Path, sys.argv[2:]):
    metrics = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
    rows.append(
        {
            "name": run.name,
            "config": json.loads((run / "run.json").read_text()),
            "exploration": exploration_statistics(run),
            "bc_loss_per_round": [round(m["bc_loss"], 4) for m in metrics],
            "bc_heldout_loss_per_round": [round(m["bc_heldout_loss"], 4) for m in metrics],
            "bc_waypoint_tuples": metrics[-1]["bc_waypoint_tuples"],
            "evaluation": json.loads((run / "result.json").read_text()),
            "timing": json.loads((run / "timing.json").read_text()),
        }
    )
    keep = out / "rows" / run.name
    keep.mkdir(parents=True, exist_ok=True)
    for name in ("metrics.jsonl", "result.json", "run.json", "timing.json"):
        shutil.copy(run / name, keep / name)
    shutil.copy(run / "policy" / "README.md", keep / "policy_card.md")
(out / "summary.json").write_text(json.dumps(rows, indent=1) + "\n")
for row in rows:
    print(row["name"], row["evaluation"]["overall"], row["evaluation"]["tasks"], "stacked", row["exploration"]["stacked"],
          "heldout", row["bc_heldout_loss_per_round"][-1])
