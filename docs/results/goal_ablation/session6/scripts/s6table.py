"""Collect session-6 goal-ablation rows from /work/gq/eval/*/ablation.json into one markdown table.

Usage: python s6table.py rows.tsv  (each line: eval folder, row name in its ablation.json, label in the table)
"""

import json
import sys
from pathlib import Path

from affordhub.metrics.evaluate import markdown_table

order = [line.split("\t") for line in Path(sys.argv[1]).read_text().splitlines() if line.strip()]
rows = {}
for folder, row, label in order:
    data = json.loads((Path("/work/gq/eval") / folder / "ablation.json").read_text())
    rows[label] = data["rows"][row]
print(markdown_table(rows))
