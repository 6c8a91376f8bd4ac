"""`affordhub experiment table2`: the paper's Table II in the simulator, from passive data to the table.

Stages (each recorded in OUT/table2_state.json when it completes; `--resume` reuses them and resumes the
interrupted one where its tool can):
1. `data`: simulated passive interactions (scripted pushes, lifts, stacks), the evaluation cubes held out;
2. `affordance`: the affordance model on those pairs (the budget's goal recipe, `affordhub.training.RECIPES`,
   at the budget's data and step counts: 16x16 cell-local codes, a move prior), or `--model`;
3. `cvae`, `pix2pix`: the baseline goal models on the same pairs, or `--cvae` / `--pix2pix`;
4. `goals`: a goal grid per generative method for the evaluation scenes (objects never seen in training);
5. per method and seed, `explore`: exploration + relabelled BC (`affordhub.exploration`), the same encoder,
   head, BC recipe, exploration noise and budget for every method; then `eval`: the final policy on every task's
   test goals, and its snapshots (learning curves) on fewer trials; `--rows-at-once` rows side by side;
6. `references`: the scripted expert and random actions on the same trials;
7. the report: table2.md, table2.json, learning_curves.png, exploration videos.

Modules, by job: `budgets` (how big each stage is), `options` (the experiment's own options; the learner's are
`affordhub.exploration.options`), `stages` (one function per stage), `rows` (the row scheduler), `statistics`
(success over seeds with intervals), `report` (table2.md / .json, curves, model cards), `run` (`run_table2`).

One goal-conditioned policy per method and seed is trained and evaluated on all three tasks, as in the paper.
Success per task = mean over seeds of the per-seed success rate, with a 95 % interval: Student-t over seeds when
there are several, Wilson over the pooled trials for one seed.
"""

from affordhub.experiments.table2.budgets import BUDGETS, Budget, ExperimentError, resize_exploration
from affordhub.experiments.table2.options import METHOD_ORDER, REFERENCES, STATE_FILE, Table2Options
from affordhub.experiments.table2.report import exploration_table, success_table
from affordhub.experiments.table2.rows import explore_config
from affordhub.experiments.table2.run import run_table2
from affordhub.experiments.table2.statistics import mean_statistics, seed_interval, summarize_over_seeds

__all__ = [
    "BUDGETS",
    "METHOD_ORDER",
    "REFERENCES",
    "STATE_FILE",
    "Budget",
    "ExperimentError",
    "Table2Options",
    "explore_config",
    "exploration_table",
    "mean_statistics",
    "resize_exploration",
    "run_table2",
    "seed_interval",
    "success_table",
    "summarize_over_seeds",
]
