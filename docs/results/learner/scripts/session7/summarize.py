"""Session 7: gather the base-rate runs and the exploration rows into explore_session7.json / .md.

    python summarize.py OUT_DIR ROW_NAME...        (reads $SCRATCH/base_rate*.json and $SCRATCH/ROW/row.json)
"""

import json
import os
import sys
from pathlib import Path

SCRATCH = Path(os.environ.get("SCRATCH", "/work/scratch_learner7"))


def pc(x: float) -> str:
    return f"{100 * x:.0f} %"


def main(out_dir: str, rows: list[str]) -> None:
    base = {}
    for path in sorted(SCRATCH.glob("base_rate*.json")):
        base |= json.loads(path.read_text())
    explored = {name: json.loads((SCRATCH / name / "row.json").read_text()) for name in rows}
    for name, row in explored.items():  # the diagnostics of closed_loop.py, goal_sensitivity.py, interaction_curve.py
        for extra in ("closed_loop", "goal_sensitivity", "interaction_curve"):
            path = SCRATCH / name / f"{extra}.json"
            if path.is_file():
                row[extra] = json.loads(path.read_text())
    out = Path(out_dir)
    (out / "explore_session7.json").write_text(json.dumps({"base_rate": base, "rows": explored}, indent=1))
    lines = [
        "# Session 7: exploration noise for the keypoint_state k = 4 head",
        "",
        "## Base interaction rate before any learning (100 oracle-goal episodes, `--updates-per-round 0`)",
        "",
        "| setting | noise mode | std | random-waypoint prob | moved > 2 cm | lifted > 3 cm | resting on another | wall s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in base.items():
        s = r["statistics"]
        lines.append(
            f"| {name} | {r['noise_mode']} | {r['noise_std']} | {r['random_waypoint_prob']} | {pc(s['moved'])} "
            f"| {pc(s['lifted'])} | {pc(s['stacked'])} | {r['wall_s']:.0f} |"
        )
    lines += [
        "",
        "## Exploration + relabelled BC, then Table II's evaluation (25 trials per test goal)",
        "",
        "| row | moved > 2 cm | lifted | resting on another | oracle goal reached | BC loss first / last | push | pick & place | stack | explore + train s | eval s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in explored.items():
        s, e = r["exploration_statistics"], r["evaluation"]
        reached = pc(s["oracle_goal_reached"]) if "oracle_goal_reached" in s else "-"
        lines.append(
            f"| {name} | {pc(s['moved'])} | {pc(s['lifted'])} | {pc(s['stacked'])} | {reached} "
            f"| {r['bc_loss_first']:.3f} / {r['bc_loss_last']:.3f} | {e['tasks']['push']} | {e['tasks']['pick_place']} "
            f"| {e['tasks']['stack']} | {r['explore_and_train_s']} | {e['eval_s']} |"
        )
    lines += [
        "",
        "## Diagnostics of the trained policies",
        "",
        "Closed loop on the test goals (`closed_loop.py POLICY 5`: 5 trials per goal, 10 per task): share of trials in",
        "which the hand went below 6 cm / an object moved > 2 cm / was lifted > 3 cm. Goal sensitivity",
        "(`goal_sensitivity.py RUN 200`): mean absolute change of the planned chunk (action units) when the goal image",
        "is swapped for another episode's final frame, against swapping the frame and state.",
        "",
        "| row | push: low / moved / lifted | pick & place | stack | goal swapped | frame and state swapped |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in explored.items():
        if "closed_loop" not in r or "goal_sensitivity" not in r:
            continue
        cells = [
            " / ".join(pc(r["closed_loop"][task][k]) for k in ("hand_below_6cm", "object_moved", "object_lifted"))
            for task in ("push", "pick_place", "stack")
        ]
        g = r["goal_sensitivity"]
        lines.append(f"| {name} | {' | '.join(cells)} | {g['goal_swapped']:.3f} | {g['frame_and_state_swapped']:.3f} |")
    lines += ["", "Commands:", ""]
    lines += [f"- {name}: `{r['command']}`" for name, r in {**base, **explored}.items()]
    (out / "explore_session7.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
