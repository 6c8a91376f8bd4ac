"""Collect grid runs into docs/results/learner/: comparison.md + comparison.json."""
import json, sys
from pathlib import Path
rows = []
for run in sorted(Path("/work/scratch_learner/grid").glob("*_*_*_*")):
    if not (run / "result.json").is_file():
        continue
    goals, head, relabel, episodes = run.name.split("_")
    r = json.loads((run / "result.json").read_text())
    t = json.loads((run / "timing.json").read_text()) if (run / "timing.json").is_file() else {}
    hist = [json.loads(l) for l in (run / "metrics.jsonl").read_text().splitlines()]
    from affordhub.exploration.report import exploration_statistics
    stats = exploration_statistics(run)
    rows.append(dict(goals=goals, head=head, relabel=relabel, episodes=int(episodes), tasks=r["tasks"], overall=r["overall"],
                     push=r["push_diagnostics"],
                     ee_low=sum(t["min_low_ee_cube_cm"] < 99 for t in r["push_trials"]) / len(r["push_trials"]),
                     ee_low_near=sum(t["min_low_ee_cube_cm"] < 5 for t in r["push_trials"]) / len(r["push_trials"]), bc_loss_first=hist[0]["bc_loss"], bc_loss_last=hist[-1]["bc_loss"],
                     explore_moved=stats.get("moved"), oracle_goal_reached=stats.get("oracle_goal_reached"),
                     oracle_goal_distance_cm=stats.get("oracle_goal_distance_cm"), **t))
out = Path(sys.argv[1]); out.mkdir(parents=True, exist_ok=True)
(out / "comparison.json").write_text(json.dumps(rows, indent=2))
lines = ["| explorer | head | relabel | episodes | push | pick & place | stack | overall | BC loss first -> last | explore: moved > 2 cm | test push: cube moved > 2 cm | test push: final / start distance (cm) | test push: EE low (< 6 cm) at all / within 5 cm of the cube | explore + train s | eval s |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
for x in rows:
    tk = x["tasks"]; p = x["push"]
    lines.append(f"| {x['goals']} | {x['head']} | {x['relabel']} | {x['episodes']} | {tk['push']['successes']}/{tk['push']['episodes']} | "
                 f"{tk['pick_place']['successes']}/{tk['pick_place']['episodes']} | {tk['stack']['successes']}/{tk['stack']['episodes']} | "
                 f"{x['overall']['successes']}/{x['overall']['episodes']} | {x['bc_loss_first']:.3f} -> {x['bc_loss_last']:.3f} | "
                 f"{100 * x['explore_moved']:.0f}% | {100 * p['cube_moved_2cm']:.0f}% | {p['final_cm']:.1f} / {p['start_cm']:.1f} | "
                 f"{100 * x['ee_low']:.0f}% / {100 * x['ee_low_near']:.0f}% | {x.get('explore_s', '')} | {x.get('eval_s', '')} |")
(out / "comparison.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
