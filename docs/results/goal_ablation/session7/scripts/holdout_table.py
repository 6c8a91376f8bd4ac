"""Held-out and training bits per code by step for priors in /work/gq/runs, as one markdown table.

Usage: python holdout_table.py [LABEL=]RUN ... (a run continued in a copy holds the first run's records too).
Each cell: held-out bits per code at that step / the mean training bits per code over the 250 steps before it
(from the run's metrics.jsonl, logged every 10 steps).
"""

import json
import sys
from pathlib import Path

WINDOW = 250

labels = {arg.partition("=")[0]: arg.partition("=")[2] or arg for arg in sys.argv[1:]}
tables = {}
for label, run in labels.items():
    records = [json.loads(line) for line in (Path("/work/gq/runs") / run / "metrics.jsonl").read_text().splitlines()]
    holdout = {r["step"]: r["bits_per_code"] for r in records if r["split"] == "holdout"}
    train = [r for r in records if r["split"] == "train"]
    cells = {}
    for step, bits in holdout.items():
        window = [r["bits_per_code"] for r in train if step - WINDOW < r["step"] <= step]
        cells[step] = f"{bits:.3f} / {sum(window) / len(window):.3f}"
    tables[label] = cells

steps = sorted({step for cells in tables.values() for step in cells})
print("| step | " + " | ".join(labels) + " |")
print("|---|" + "---|" * len(labels))
for step in steps:
    print(f"| {step} | " + " | ".join(tables[label].get(step, "–") for label in labels) + " |")
