"""Session 10: gather the base-rate runs, the exploration rows, the offline rows and the diagnostics under $SCRATCH
into OUT/summary.json.

    python summarize.py OUT_DIR        (from a code snapshot, PYTHONPATH set to it)
"""

import json
import os
import sys
from pathlib import Path

import numpy as np

from affordhub.exploration.buffer import EpisodeRecord
from affordhub.exploration.report import exploration_statistics

SCRATCH = Path(os.environ.get("SCRATCH", "/work/s10"))


def goal_reaching(run: Path, block: int = 50) -> list[dict]:
    """Per block of episodes: moved > 2 cm, the oracle goal's object within 5 cm of its goal (3-D), the image-read
    goal push's object within 5 cm (table plane) of where the goal image shows it, and the share of episodes whose
    goal shows a push."""
    rows = []
    for path in sorted((run / "episodes").glob("*.npz")):
        episode = EpisodeRecord.load(path)
        p = episode.object_positions
        moved = bool((np.linalg.norm(p[:, :, :2] - p[0, :, :2], axis=-1).max(0) > 0.02).any())
        oracle = np.asarray(episode.metadata["oracle_goal_positions"])
        reached = np.nan
        if np.isfinite(oracle).all():  # as `exploration_statistics`: the oracle's object, 3-D, within 5 cm
            i = episode.metadata["goal_sampler"]["object_index"]
            reached = float(np.linalg.norm(p[-1, i] - oracle[i]) < 0.05)
        push = episode.metadata.get("goal_push")
        push_reached = np.nan
        if push:
            i = int(np.argmin(np.linalg.norm(p[0, :, :2] - np.array(push["start_xy"]), axis=1)))
            push_reached = float(np.linalg.norm(p[-1, i, :2] - np.array(push["goal_xy"])) < 0.05)
        rows.append((moved, reached, push_reached, push is not None))
    table = np.array(rows, float)
    blocks = []
    for start in range(0, len(table), block):
        part = table[start : start + block]
        share = lambda column: None if np.isnan(part[:, column]).all() else float(np.nanmean(part[:, column]))  # noqa: E731
        blocks.append({
            "episodes": f"{start}-{start + len(part) - 1}", "moved": share(0), "oracle_goal_reached": share(1),
            "goal_push_reached": share(2), "with_goal_push": share(3),
        })  # fmt: skip
    return blocks


def main(out_dir: str) -> None:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"base_rates": {}, "rows": {}, "offline": {}, "diagnostics": {}}
    for run in sorted(SCRATCH.glob("base_*")):
        if (run / "run.json").is_file():
            summary["base_rates"][run.name[5:]] = {
                "run.json": json.loads((run / "run.json").read_text()),
                "wall_s_line": (SCRATCH / f"{run.name}.log").read_text().strip().splitlines()[-1],
                "exploration_statistics": exploration_statistics(run),
                "goal_reaching": goal_reaching(run, 100),
            }
    for row in sorted(SCRATCH.glob("*/row.json")):
        run = row.parent
        key = "offline" if run.name.startswith("off_") else "rows"
        record = json.loads(row.read_text())
        if key == "rows":
            record["goal_reaching"] = goal_reaching(run)
        summary[key][run.name] = record
    for path in sorted(SCRATCH.glob("diag_*.json")):
        summary["diagnostics"][path.stem[5:]] = json.loads(path.read_text())
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(f"wrote {out / 'summary.json'}")


if __name__ == "__main__":
    main(*sys.argv[1:])
