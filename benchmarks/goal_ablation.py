"""Goal-quality ablation: several trained models and sampling settings on one set of held-out scenes.

    python benchmarks/goal_ablation.py --scenes 24 --out docs/results/goal_ablation \
        --row "demo recipe" runs/prior/policy \
        --row "demo recipe, T 0.7" runs/prior/policy temperature=0.7 \
        --row "1200 episodes" runs/prior1200/policy

Each `--row NAME PATH [FIELD=VALUE ...]` is one model folder with `SamplingOptions` fields (temperature, top_k,
top_p, copy_bias, num_samples, seed). The scenes are drawn once (`affordhub.metrics.make_scenes`), so every row
is measured on the same scenes, like one `affordhub metrics` call per row with the same `--scene-seed`. Writes
OUT/ablation.json (every row, the references, the settings), OUT/ablation.md and OUT/rows/<row>/ (that row's
metrics.json and goal grid).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")


def parse_row(entry: list[str]):
    """[NAME, PATH, FIELD=VALUE, ...] -> (name, path, SamplingOptions)."""
    from affordhub.metrics import SamplingOptions

    if len(entry) < 2:
        raise SystemExit(f"--row {entry}: give NAME PATH [FIELD=VALUE ...]")
    name, path, *settings = entry
    fields = {f.name: f.type for f in dataclasses.fields(SamplingOptions)}
    values = {}
    for setting in settings:
        key, _, value = setting.partition("=")
        if key not in fields:
            raise SystemExit(f"--row {name}: unknown sampling field {key!r} (known: {', '.join(fields)})")
        values[key] = json.loads(value)
    return name, path, SamplingOptions(**values)


def main(argv: list[str] | None = None) -> int:
    """Run the rows and write the table."""
    import torch

    torch.set_num_threads(1)
    from affordhub.metrics import make_scenes, run_metrics
    from affordhub.metrics.evaluate import COPY_ROW, PAIRS_ROW, file_slug, markdown_table

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--row", nargs="+", action="append", required=True, metavar="NAME PATH [FIELD=VALUE]")
    parser.add_argument("--scenes", type=int, default=24)
    parser.add_argument("--scene-seed", type=int, default=1000)
    parser.add_argument("--scene-objects", choices=("held-out", "seen"), default="held-out")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    rows_spec = [parse_row(entry) for entry in args.row]

    started = time.perf_counter()
    scenes = make_scenes(args.scenes, seed=args.scene_seed, progress=True, objects=args.scene_objects)
    table, settings, reconstructed = {}, {}, set()
    for name, path, options in rows_spec:
        row_started = time.perf_counter()
        rows = run_metrics({name: path}, scenes, options, out=args.out / "rows" / file_slug(name), command="")
        table[name] = rows[name]
        if f"{name} (reconstruction)" in rows and path not in reconstructed:  # one per model folder
            table[f"{name} (reconstruction)"] = rows[f"{name} (reconstruction)"]
            reconstructed.add(path)
        table.setdefault(COPY_ROW, rows[COPY_ROW])
        table.setdefault(PAIRS_ROW, rows[PAIRS_ROW])
        settings[name] = {
            "path": path,
            "sampling": dataclasses.asdict(options),
            "seconds": round(time.perf_counter() - row_started, 1),
        }
        print(f"{name}: {time.perf_counter() - row_started:.0f} s", flush=True)
    references = {k: table.pop(k) for k in (COPY_ROW, PAIRS_ROW)}
    table.update(references)
    args.out.mkdir(parents=True, exist_ok=True)
    command = "python benchmarks/goal_ablation.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    (args.out / "ablation.json").write_text(
        json.dumps(
            {
                "command": command,
                "scenes": len(scenes),
                "scene_seed": args.scene_seed,
                "rows": table,
                "settings": settings,
                "seconds": round(time.perf_counter() - started, 1),
            },
            indent=1,
        )
    )
    (args.out / "ablation.md").write_text(f"Command: `{command}`\n\n{markdown_table(table)}\n")
    print(markdown_table(table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
