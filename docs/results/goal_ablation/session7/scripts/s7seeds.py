"""Mean and range over sampling seeds of goal-ablation rows in /work/gq/eval/*/ablation.json.

Usage: python s7seeds.py seeds.tsv  (each line: eval folder, row name in its ablation.json, label; lines with the
same label are the same checkpoint sampled with different seeds and are summarised together)
"""

import json
import sys
from pathlib import Path

COLUMNS = {
    "objects_present": "objects present in colour",
    "goals_inventing": "goals inventing an object",
    "change_rate": "change rate",
    "valid_change_rate": "valid change",
}

groups: dict[str, list[dict]] = {}
for line in Path(sys.argv[1]).read_text().splitlines():
    if not line.strip():
        continue
    folder, row, label = line.split("\t")
    data = json.loads((Path("/work/gq/eval") / folder / "ablation.json").read_text())
    groups.setdefault(label, []).append(data["rows"][row])

print("| model | seeds | " + " | ".join(COLUMNS.values()) + " |")
print("|---|---|" + "---|" * len(COLUMNS))
for label, rows in groups.items():
    cells = []
    for key in COLUMNS:
        values = [100 * r[key] for r in rows]
        cells.append(f"{sum(values) / len(values):.0f} % ({min(values):.0f}-{max(values):.0f})")
    print(f"| {label} | {len(rows)} | " + " | ".join(cells) + " |")
