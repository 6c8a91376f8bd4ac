"""Session 9: one line per (model, sampling, scene set) over the sampling seeds of evals/*/ablation.json.

    python summarize.py evals > summary.md
"""

import json
import sys
from collections import defaultdict
from pathlib import Path

groups = defaultdict(list)
for path in sorted(Path(sys.argv[1]).glob("*/ablation.json")):
    name, scene_part, _seed = path.parent.name.rsplit("_", 2)
    document = json.loads(path.read_text())
    row = next(v for k, v in document["rows"].items() if "seed" in k and "reconstruction" not in k)
    recon = next(v for k, v in document["rows"].items() if "reconstruction" in k)
    groups[(name, document["scenes"], document["scene_seed"])].append((row, recon))


def span(values, scale=100, digits=0):
    low, high = min(values) * scale, max(values) * scale
    text = f"{low:.{digits}f}" if round(low, digits) == round(high, digits) else f"{low:.{digits}f}-{high:.{digits}f}"
    return text


print("| model | scenes (seed) | seeds | objects present in colour | goals inventing | change rate | valid change |"
      " mean move (cm) | diversity | to nearest reachable | vs input's own | VQ round trip kept / inventing |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|")
for (name, scenes, scene_seed), rows in groups.items():
    r = [row for row, _ in rows]
    recon = rows[0][1]
    print(f"| {name} | {scenes} ({scene_seed}) | {len(r)} | {span([x['objects_present'] for x in r])} % |"
          f" {span([x['goals_inventing'] for x in r])} % | {span([x['change_rate'] for x in r])} % |"
          f" {span([x['valid_change_rate'] for x in r])} % | {span([x['mean_move_cm'] for x in r], 1, 1)} |"
          f" {span([x['diversity_rmse'] for x in r], 1, 3)} | {span([x['goal_to_reachable_rmse'] for x in r], 1, 3)} |"
          f" {span([x['plausibility_ratio'] for x in r], 1, 2)}x |"
          f" {recon['objects_present'] * 100:.0f} / {recon['goals_inventing'] * 100:.0f} % |")
