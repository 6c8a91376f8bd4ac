#!/bin/bash
# The benchmarks whose outputs this folder keeps; run from the repository root with the project's venv active.
set -euo pipefail
OUT=${1:-benchmarks_out}
mkdir -p "$OUT"
# Random actions' interaction rate, delta vs position mode (push and stack scenes, then the exploration scene).
python benchmarks/interaction.py --episodes 200 --sigma 0.3 --workers 2 --scenes push,stack \
    --out "$OUT/interaction.jsonl" --summary "$OUT/interaction.json"
python benchmarks/interaction.py --episodes 200 --sigma 0.3 --workers 2 --scenes explore \
    --out "$OUT/interaction.jsonl" --summary "$OUT/interaction.json"
# experiment table2's rows side by side vs one at a time: the paper's learner, the push-rule ablation, 120 episodes.
python benchmarks/table2_rows.py | tee "$OUT/table2_rows_paper.txt"
python benchmarks/table2_rows.py --learner push-rule-ablation --updates-per-round 20 | tee "$OUT/table2_rows_push_rule_ablation.txt"
python benchmarks/table2_rows.py --episodes 120 --seeds 1 | tee "$OUT/table2_rows_paper120.txt"
