"""Collect session-5 goal-ablation rows from /work/gq/eval/s5/*/ablation.json into one markdown table."""
import json, sys
from pathlib import Path
sys.path.insert(0, "/work/gq/code2")
from affordhub.metrics.evaluate import markdown_table
order = [l.split("\t") for l in Path(sys.argv[1]).read_text().splitlines() if l.strip()]  # folder \t row \t label
rows = {}
for folder, row, label in order:
    d = json.loads((Path("/work/gq/eval/s5") / folder / "ablation.json").read_text())
    rows[label] = d["rows"][row]
print(markdown_table(rows))
