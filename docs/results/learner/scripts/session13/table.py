"""Session 13: Table II over three seeds from the rows of sessions 12 and 13 (their summary.json files, written by
session 11's summarize.py) and the references (references.sh), with `experiment table2`'s own row and exploration
tables -> OUT/table2.md and OUT/table2.json.

    python table.py OUT SUMMARY_JSON... (PYTHONPATH at a checkout with those helpers; SCRATCH: where the rows are)
"""
import json, os, sys
from pathlib import Path
from affordhub.experiments.table2 import (METHOD_ORDER, REFERENCES, exploration_table, mean_statistics, success_table,
                                         summarize_over_seeds)
from affordhub.exploration.report import METHOD_TITLES

SCRATCH = Path(os.environ.get("SCRATCH", "/work/s12"))
SEED_SUFFIX = {0: "", 1: "_s1", 2: "_s2"}
COMMAND = "EPISODES=2400 PER_ROUND=300 SEED=S docs/results/learner/scripts/session12/row.sh NAME GOALS"


def evaluation(counts: dict) -> dict:
    """eval_policy.py's "successes/trials" strings -> an `evaluate_position_mode`-style summary."""
    def entry(text):
        successes, trials = map(int, text.split("/"))
        return {"successes": successes, "episodes": trials, "pc_success": 100 * successes / trials}
    return {"tasks": {task: entry(text) for task, text in counts["tasks"].items()}, "overall": entry(counts["overall"])}


def main(out, *summaries):
    out = Path(out)
    rows = {r["name"]: r for path in summaries for r in json.loads(Path(path).read_text())}
    table, stats, per_seed, seconds = {}, {}, {}, {}
    for method in METHOD_ORDER:
        names = [f"{method}_x3{SEED_SUFFIX[s]}" for s in SEED_SUFFIX if f"{method}_x3{SEED_SUFFIX[s]}" in rows]
        chosen = [rows[n] for n in names]
        assert all(r["config"]["seed"] == s for r, s in zip(chosen, SEED_SUFFIX)), f"{method}: seeds out of order"
        table[method] = summarize_over_seeds([evaluation(r["evaluation"]) for r in chosen])
        stats[method] = mean_statistics([r["exploration"] for r in chosen])
        per_seed[method] = {n: rows[n]["evaluation"]["overall"] for n in names}
        seconds[method] = [r["timing"]["explore_train_s"] + r["timing"]["eval_s"] for r in chosen]
    goals = list(rows[f"{METHOD_ORDER[0]}_x3"]["evaluation"]["per_goal"])
    per_goal = {}
    for method in METHOD_ORDER:
        cells = [[int(x) for x in rows[n]["evaluation"]["per_goal"][g].split("/")] for n in per_seed[method] for g in goals]
        per_goal[method] = {
            g: f"{sum(c[0] for c in cells[i::len(goals)])}/{sum(c[1] for c in cells[i::len(goals)])}" for i, g in enumerate(goals)
        }
    for reference in REFERENCES:
        result = json.loads((SCRATCH / f"{reference}_ref" / "result.json").read_text())
        table[reference] = summarize_over_seeds([evaluation(result)])
    seeds = {m: len(per_seed[m]) for m in METHOD_ORDER}
    lines = [
        "# Table II in simulation: session 12's recipe over three seeds",
        "",
        "Per method and seed: 2,400 exploration episodes x 15 position-mode actions (8 rounds of 300 episodes, 300 BC "
        "updates of batch 128 after each: 2,400 updates), one goal-conditioned policy for all three tasks; action head "
        "`keypoint_state` (pixel keypoints and the hand's state, not the paper's) planning 4 actions at once; "
        "hindsight relabelling `final` on the starts of the waypoint chunks only (the exploration rule's moves, not "
        "the policy's own chunks); exploration noise N(0, 0.5^2) drawn per action, a chunk replaced with probability "
        "0.5 by a push of the object the goal image shows moved (a random waypoint over the objects when it shows "
        "none). Only the goal sampler / explorer differs between rows. Evaluation: 25 trials per test goal (2 per "
        "task), the same trials (evaluation seed 0) for every seed and the references. Success: mean over seeds "
        "[95% Student-t interval over seeds; Wilson over the trials for the one-seed references] (successes/trials).",
        "",
        *success_table(table, [*METHOD_ORDER, *REFERENCES]),
        "",
        "Seeds per row: " + ", ".join(f"{m} {seeds[m]}" for m in METHOD_ORDER) + ".",
        "Per seed (overall, of 150): " + "; ".join(f"{m} " + ", ".join(per_seed[m].values()) for m in METHOD_ORDER) + ".",
        "",
        "## Per test goal (successes over all seeds; 25 trials per goal and seed)",
        "",
        "| Method | " + " | ".join(goals) + " |",
        "|---|" + "---|" * len(goals),
        *[f"| {METHOD_TITLES[m]} | " + " | ".join(per_goal[m][g] for g in goals) + " |" for m in METHOD_ORDER],
        "",
        "## Exploration statistics (true simulator state, all exploration episodes, mean over seeds)",
        "",
        *exploration_table(stats, METHOD_ORDER),
        "",
        "Oracle goal reached: the moved object ended within 5 cm of its goal position (mean distance in brackets). "
        "Goal closeness is not computed for these rows (the encoder of row.sh is an untrained VQ-VAE: its code "
        "distances mean nothing).",
        "",
        f"Command per row: `{COMMAND}` (GOALS: oracle, none, curiosity, ours:DEMO/runs/prior/policy, "
        "cvae:CVAE/model, pix2pix:PIX2PIX/model; seed 0 and seed 1 of oracle and ours in session 12, the rest in "
        "session 13 through `scripts/session13/queue.sh`), references `scripts/session13/references.sh`. "
        "Explore + train + evaluate per row, one core each, two rows at a time: "
        + "; ".join(f"{m} " + ", ".join(f"{s / 60:.0f}" for s in seconds[m]) + " min" for m in METHOD_ORDER)
        + f"; {sum(sum(v) for v in seconds.values()) / 3600:.1f} core-hours in all.",
    ]
    (out / "table2.md").write_text("\n".join(lines) + "\n")
    document = {"recipe_command": COMMAND, "rows": table, "exploration_statistics": stats, "per_seed_overall": per_seed,
                "per_goal": per_goal, "row_seconds": seconds}
    (out / "table2.json").write_text(json.dumps(document, indent=2))
    print("\n".join(lines))


if __name__ == "__main__":
    main(*sys.argv[1:])
