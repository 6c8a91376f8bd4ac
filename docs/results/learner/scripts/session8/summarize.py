"""Session 8: gather the offline BC rows (offline_bc.py) and the exploration rows (run_row.py) into
bc_tuples_session8.json / .md.

    python summarize.py OUT_DIR NAME...        (reads $SCRATCH/NAME/row.json, and task_cube.json (task_cube.py),
                                                interaction_curve.json and goal_sensitivity.json (session 7's scripts) where present)
"""

import json
import os
import sys
from pathlib import Path

SCRATCH = Path(os.environ.get("SCRATCH", "/work/scratch_contact8"))


def pc(x: float) -> str:
    return f"{100 * x:.0f} %"


def closed_loop_cells(row: dict) -> list[str]:
    loop = row["closed_loop"]
    return [" / ".join(pc(loop[t][k]) for k in ("hand_below_6cm", "object_moved", "object_lifted"))
            for t in ("push", "pick_place", "stack")]  # fmt: skip


def main(out_dir: str, names: list[str]) -> None:
    rows = {name: json.loads((SCRATCH / name / "row.json").read_text()) for name in names}
    for name, row in rows.items():
        for extra in ("task_cube", "interaction_curve", "goal_sensitivity"):
            path = SCRATCH / name / f"{extra}.json"
            if path.is_file():
                row[extra] = json.loads(path.read_text())
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bc_tuples_session8.json").write_text(json.dumps(rows, indent=1))
    lines = [
        "# Session 8: behaviour cloning on all tuples or on the contact tuples only (keypoint_state, k = 4)",
        "",
        "## Offline: a fresh head on session 7's 300-episode buffers, 6,000 updates, batch 128, seed 0",
        "",
        "| row | buffer | BC tuples | tuples drawn from | BC loss first / last 600 | push | pick & place | stack "
        "| closed loop push: low / moved / lifted | pick & place | stack | train s (load) | eval s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        if "buffer" not in r:
            continue
        e = r["evaluation"]
        tuples = r["bc_tuples"] + (f", window {r['contact_window']}" if r["bc_tuples"] == "contact" else "")
        load = f"{r['load_before'][0]:.1f}-{r['load_after_train'][0]:.1f}"
        lines.append(
            f"| {name} | {Path(r['buffer']).name} | {tuples} | {r['contact_tuples']} of {r['transitions']} "
            f"| {r['bc_loss_per_600_updates'][0]:.3f} / {r['bc_loss_per_600_updates'][-1]:.3f} | {e['tasks']['push']} "
            f"| {e['tasks']['pick_place']} | {e['tasks']['stack']} | "
            + " | ".join(closed_loop_cells(r))
            + f" | {r['train_s']} ({load}) | {e['eval_s']} |"
        )
    lines += [
        "",
        "## Exploration + BC on contact tuples, then Table II's evaluation (25 trials per test goal)",
        "",
        "| row | moved > 2 cm | lifted | oracle goal reached | BC loss first / last | contact tuples at the end "
        "| push | pick & place | stack | closed loop push: low / moved / lifted | pick & place | stack "
        "| explore + train s (load) | eval s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        if "buffer" in r:
            continue
        s, e = r["exploration_statistics"], r["evaluation"]
        reached = pc(s["oracle_goal_reached"]) if "oracle_goal_reached" in s else "-"
        load = f"{r['load_before'][0]:.1f}-{r['load_after'][0]:.1f}"
        lines.append(
            f"| {name} | {pc(s['moved'])} | {pc(s['lifted'])} | {reached} "
            f"| {r['bc_loss_first']:.3f} / {r['bc_loss_last']:.3f} | {r['bc_contact_tuples_last']} "
            f"| {e['tasks']['push']} | {e['tasks']['pick_place']} | {e['tasks']['stack']} | "
            + " | ".join(closed_loop_cells(r))
            + f" | {r['explore_and_train_s']} ({load}) | {e['eval_s']} |"
        )
    lines += [
        "",
        "## The task's own cube on the test goals (task_cube.py, 5 trials per goal, 10 per task)",
        "",
        "| row | push: cube moved / other moved / cube ended 2 cm closer | pick & place | stack |",
        "|---|---|---|---|",
    ]
    for name, r in rows.items():
        if "task_cube" in r:
            cells = [
                " / ".join(
                    pc(r["task_cube"][t][k])
                    for k in ("task_cube_moved", "other_object_moved", "cube_ended_closer_by_2cm")
                )
                for t in ("push", "pick_place", "stack")
            ]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "Commands:", ""] + [f"- {name}: `{r['command']}`" for name, r in rows.items()]
    (out / "bc_tuples_session8.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
