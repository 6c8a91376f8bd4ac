"""Post-hoc train MSE of the chosen action (and, for several hypotheses, of the best one) of a bc.py run, over every
(o_t, a_t, o_T) of the data it trained on; written into its row.json as train_mse (/ train_mse_best_hypothesis)."""
import json, sys, numpy as np, torch
torch.set_num_threads(1)
from pathlib import Path
from affordhub.policies.affordance import AffordancePolicy
run = Path(sys.argv[1]); row = json.loads((run / "row.json").read_text())
d = np.load(f"/work/scratch_learner2/expert_data_{row['demos'] // 3 if row.get('train_tasks', 'push,pick_place,stack').count(',') == 2 else 50}.npz")
frames, states, actions, lengths = d["frames"], d["states"], d["actions"], d["lengths"]
per_task = len(lengths) // 3
tasks = row.get("train_tasks", "push,pick_place,stack").split(",")
eps = [e for e in range(len(lengths)) if ("push", "pick_place", "stack")[e // per_task] in tasks]
fo = np.cumsum(lengths + 1) - (lengths + 1); ao = np.cumsum(lengths) - lengths
head = AffordancePolicy.from_pretrained(run / "policy").action_head.eval()
chosen, best = [], []
with torch.no_grad():
    for e in eps:
        ci = fo[e] + np.arange(lengths[e]); gi = np.full_like(ci, fo[e] + lengths[e])
        x = torch.from_numpy(frames[ci]).permute(0, 3, 1, 2).float() / 255; g = torch.from_numpy(frames[gi]).permute(0, 3, 1, 2).float() / 255
        tgt = torch.from_numpy(actions[ao[e] + np.arange(lengths[e])])
        if head.takes_state:
            s = torch.from_numpy(states[ci]).float()
            hyp, _ = head.hypotheses(x, g, s); best.append(((hyp - tgt[:, None]) ** 2).mean(-1).min(1).values)
            p = head(x, g, s)
        else:
            p = head(x, g)
        chosen.append(((p - tgt) ** 2).mean(1))
row["train_mse"] = float(torch.cat(chosen).mean())
if best: row["train_mse_best_hypothesis"] = float(torch.cat(best).mean())
(run / "row.json").write_text(json.dumps(row, indent=1))
print(run.name, row["train_mse"], row.get("train_mse_best_hypothesis"))
