"""Collect row.json of the session-5 expert-BC runs into expert_bc_session5.json / .md (in the order given)."""
import json, sys
from pathlib import Path
out = Path(sys.argv[1]); names = sys.argv[2:]
rows = [json.loads((Path("/work/scratch_learner2") / n / "row.json").read_text()) for n in names]
(out / "expert_bc_session5.json").write_text(json.dumps(rows, indent=1))
lines = ["| run | head | trained on (demos) | updates | batch | lr | cosine | channels | mirror | modes | train loss first -> last | train MSE (chosen action) | train MSE (best hypothesis) | push | pick & place | stack | overall | train s | eval s | load (1/5/15 min) |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
for r in rows:
    mse = f"{r['train_mse']:.4f}" if "train_mse" in r else "–"
    lines.append(f"| {r['name']} | {r['head']} | {r.get('train_tasks', 'push,pick_place,stack')} ({r['demos']}) | {r['updates']} | {r['batch']} | {r['lr']:g} | "
                 f"{'yes' if r['cosine'] else 'no'} | {r['channels']} | {'yes' if r.get('hflip') else 'no'} | {r.get('modes', 1)} | {r['loss_first']:.3f} -> {r['loss_last']:.4f} | {mse} | "
                 + (f"{r['train_mse_best_hypothesis']:.4f}" if r.get('modes', 1) > 1 else "–") + " | "
                 f"{r['tasks']['push']} | {r['tasks']['pick_place']} | {r['tasks']['stack']} | {r['overall']} | {r['train_s']} | {r['eval_s']} | "
                 + " / ".join(f"{x:.1f}" for x in r["load"]) + " |")
(out / "expert_bc_session5.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
