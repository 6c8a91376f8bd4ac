"""Collect the expert-data BC runs into docs/results/learner/expert_bc.{md,json}."""
import json, re, sys
from pathlib import Path
rows = []
for name, log in (("keypoint", "expert.log"), ("mlp", "expert.log"), ("keypoint_3000", "expert3000.log"),
                  ("mlp_3000", "expert_more.log"), ("keypoint_450demos_3000", "expert_more.log"), ("keypoint32_lr3e-3_3000", "expert_k32.log")):
    run = Path("/work/scratch_learner/expert") / name
    if not (run / "result.json").is_file():
        continue
    r = json.loads((run / "result.json").read_text())
    trials = r["push_trials"]
    demos = 450 if "450" in name else 150
    updates = 3000 if "3000" in name else 600
    meta = json.loads((run / "policy" / "config.json").read_text())
    variant = f"{meta['action_head_type']} ({meta['action_conv_channels']} ch, lr 3e-3)" if "lr3e-3" in name else meta["action_head_type"]
    rows.append(dict(head=variant, demos=demos, updates=updates, tasks=r["tasks"], overall=r["overall"],
                     push_final_cm=r["push_diagnostics"]["final_cm"], push_start_cm=r["push_diagnostics"]["start_cm"],
                     push_cube_moved_2cm=r["push_diagnostics"]["cube_moved_2cm"],
                     ee_low=sum(t["min_low_ee_cube_cm"] < 99 for t in trials) / len(trials),
                     ee_low_near=sum(t["min_low_ee_cube_cm"] < 5 for t in trials) / len(trials)))
out = Path(sys.argv[1]); out.mkdir(parents=True, exist_ok=True)
(out / "expert_bc.json").write_text(json.dumps(rows, indent=2))
lines = ["| head | expert demos (3 tasks) | BC updates | push | pick & place | stack | overall | test push: cube moved > 2 cm | final / start distance (cm) | EE low at all / within 5 cm of the cube |",
         "|---|---|---|---|---|---|---|---|---|---|"]
for x in rows:
    tk = x["tasks"]
    lines.append(f"| {x['head']} | {x['demos']} | {x['updates']} | {tk['push']['successes']}/{tk['push']['episodes']} | {tk['pick_place']['successes']}/{tk['pick_place']['episodes']} | "
                 f"{tk['stack']['successes']}/{tk['stack']['episodes']} | {x['overall']['successes']}/{x['overall']['episodes']} | {100 * x['push_cube_moved_2cm']:.0f}% | "
                 f"{x['push_final_cm']:.1f} / {x['push_start_cm']:.1f} | {100 * x['ee_low']:.0f}% / {100 * x['ee_low_near']:.0f}% |")
(out / "expert_bc.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
