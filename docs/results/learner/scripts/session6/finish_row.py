"""Session 6: evaluate a bc.py run whose training finished but whose saving stopped at the model card (c4_6000: the
worktree was rebased under it, and the card renderer read a config field the running process's config lacked).
Its policy folder (config, weights, processors) was complete; the training figures come from its log.

python finish_row.py RUN  with env DATA, CHUNK, UPDATES, EVAL as the run had them."""
import json, os, re, sys, time
from pathlib import Path
import torch
torch.set_num_threads(1)
from affordhub.exploration.evaluation import evaluate_position_mode
E = os.environ.get
run = Path(sys.argv[1]); log = Path(f"{run}.log").read_text()
losses = [float(x) for x in re.findall(r"loss ([0-9.]+) \(", log)]
first, chunk_mse = re.search(r"first action ([0-9.]+), of the chunk ([0-9.]+)", log).groups()
train_s = int(re.findall(r"loss [0-9.]+ \(([0-9]+)s\)", log)[-1])
t1, load = time.time(), os.getloadavg()
summary = evaluate_position_mode(str(run / "policy"), run / "eval", int(E("EVAL", "25")), 0, 1, videos=0, progress=False, label=run.name)
row = dict(name=run.name, data=Path(E("DATA", "/work/scratch_learner6/expert_50.npz")).name, train_tasks="push,pick_place,stack", demos=150,
           actions=int(re.search(r"episodes, ([0-9]+) actions", log).group(1)), updates=int(E("UPDATES", "6000")), batch=128, lr=1e-3,
           chunk=int(E("CHUNK", "1")), loss_first=losses[0], loss_last=losses[-1], train_mse=float(first), train_mse_chunk=float(chunk_mse),
           train_s=train_s, eval_s=round(time.time() - t1), load_after_train=load, load_after_eval=os.getloadavg(), trials_per_goal=int(E("EVAL", "25")),
           tasks={k: f"{v['successes']}/{v['episodes']}" for k, v in summary["tasks"].items()},
           overall=f"{summary['overall']['successes']}/{summary['overall']['episodes']}",
           note="training figures from the log (loss_last: the mean of the last 100 losses at step 5999); load taken before the evaluation")
(run / "row.json").write_text(json.dumps(row, indent=1)); print(json.dumps(row), flush=True)
