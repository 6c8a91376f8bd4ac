"""Session 6: the rows of bc.py runs (row.json + eval/eval_info.json) -> RESULTS/expert_bc_session6.json and a table.

python summarize.py RESULTS RUN_DIR...   (prints the markdown table; writes the json)"""
import json, sys
from pathlib import Path

rows = []
for run in map(Path, sys.argv[2:]):
    row = json.loads((run / "row.json").read_text())
    info = json.loads((run / "eval" / "eval_info.json").read_text())
    row["per_goal"] = {f"{t['task_group']}/{t['task_id']}": f"{t['aggregated']['n_successes']}/{t['aggregated']['n_episodes']}" for t in info["per_task"]}
    # Of the successful trials (the runner's interaction statistics cover the episodes the env ended itself): the
    # share in which the cube was lifted more than 3 cm (`affordhub.sim.interaction`), i.e. picked rather than pushed.
    row["lifted_in_successes"] = {f"{t['task_group']}/{t['task_id']}": t["aggregated"]["interaction"]["lifted"] for t in info["per_task"] if t["aggregated"]["n_successes"]}
    rows.append(row)
(Path(sys.argv[1]) / "expert_bc_session6.json").write_text(json.dumps(rows, indent=1) + "\n")
print("| run | data | chunk | updates | train loss first -> last | train MSE (first action) | train MSE (chunk) | push | pick & place | stack | push per goal (0 / 1) | pick & place per goal (0 / 1) | train s | eval s | load after train (1/5/15 min) |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    g = r["per_goal"]
    print(f"| {r['name']} | {r['data']} | {r['chunk']} | {r['updates']} | {r['loss_first']:.3f} -> {r['loss_last']:.4f} | {r['train_mse']:.4f} | {r['train_mse_chunk']:.4f} | "
          f"{r['tasks']['push']} | {r['tasks']['pick_place']} | {r['tasks']['stack']} | {g['push/0']} / {g['push/1']} | {g['pick_place/0']} / {g['pick_place/1']} | "
          f"{r['train_s']} | {r['eval_s']} | {' / '.join(f'{x:.1f}' for x in r['load_after_train'])} |")
