"""Every benchmark of `benchmarks/` in one command (`make bench`), each at a size meant to finish all of them in
about 15 minutes on a quiet 2-core machine, or at toy size (`--tiny`, to check that each one runs).

Each benchmark runs as its own process, one after the other, with a time limit (a benchmark past it is stopped and
recorded as timed out, with the output it printed). Its figures are read from what it prints: the `result: NAME:
VALUE (... target <= X)` lines of the benchmarks that print them (`sample.py`, `gpu.py`), and for the others the
lines that state their targets. Writes OUT/<name>.json and OUT/<name>.md per benchmark (`record.py`: the machine's
cores, load average before and after, library versions, the date, the figures against their targets, the output;
`gpu.py` writes its own), OUT/summary.json and OUT/summary.md, and prints the summary table: each figure, its
target, whether it is met. A benchmark that is skipped (it needs trained models, or `gpu.py` without a GPU) writes
nothing, so its earlier results stay.

    python benchmarks/run_all.py [--out docs/results/benchmarks] [--only sample,env] [--tiny]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from record import Metric, load_average, machine, metrics_table, write_result

HERE = Path(__file__).resolve().parent
RESULT_LINE = re.compile(
    r"^result: (?P<name>.+?): (?P<value>[-\d.e+]+|nan) \(.*target (?P<target>[<>]= [\d.]+)\)$", re.M
)


@dataclass(frozen=True)
class Figure:
    """A figure a benchmark prints without a `result:` line: the regex whose first group is its value."""

    name: str
    pattern: str
    target: str = ""


@dataclass(frozen=True)
class Benchmark:
    """How `make bench` runs one script of `benchmarks/`: its arguments (full and `--tiny`), time limit, figures."""

    name: str
    arguments: tuple[str, ...] = ()
    tiny: tuple[str, ...] = ()
    limit_s: int = 300
    figures: tuple[Figure, ...] = field(default_factory=tuple)
    skip: str = ""  # why `make bench` does not run it ("" runs it)
    own_record: bool = False  # it writes OUT/<name>.json and .md itself (`--out OUT`)


BENCHMARKS = (
    Benchmark(
        "sample",
        (
            "--presets",
            "small",
            "paper",
            "--batch-sizes",
            "1",
            "8",
            "--decode-steps",
            "32",
            "--repeats",
            "5",
            "--threads",
            "2",
        ),
        ("--presets", "small", "--batch-sizes", "1", "--decode-steps", "2", "--repeats", "2", "--no-recompute"),
        limit_s=300,
    ),
    Benchmark(
        "explore",
        ("--episodes", "12", "--steps", "15", "--repeats", "3"),
        ("--episodes", "2", "--steps", "3", "--repeats", "1"),
        limit_s=240,
        figures=(
            Figure(
                "loop / bare env (replayed episodes), 1 worker",
                r"1 worker\s+\(steps/s\)(?:\s+[\d.]+){4}\s+([\d.]+)",
                ">= 0.7",
            ),
            Figure(
                "loop / bare env (random actions), 1 worker",
                r"1 worker\s+\(steps/s\)(?:\s+[\d.]+){3}\s+([\d.]+)",
                ">= 0.7",
            ),
            Figure(
                "loop / bare env (replayed episodes), 2 workers",
                r"2 workers\s*\(steps/s\)(?:\s+[\d.]+){4}\s+([\d.]+)",
                ">= 0.7",
            ),
        ),
    ),
    Benchmark(
        "env",
        ("--steps", "300", "--rounds", "3", "--episodes", "24"),
        ("--steps", "10", "--rounds", "1", "--episodes", "3"),
        limit_s=150,
        figures=(
            Figure("env.step / raw MuJoCo, wall", r"\[wall\] overhead ratio env / raw: ([\d.]+)x", "<= 1.3"),
            Figure("env.step / raw MuJoCo, CPU", r"\[cpu \] overhead ratio env / raw: ([\d.]+)x", "<= 1.3"),
        ),
    ),
    Benchmark(
        "convert",
        ("--videos", "60"),
        ("--videos", "2", "--frames", "8"),
        limit_s=240,
        figures=(
            Figure("convert, 1 worker / plain LeRobot loop", r"affordhub 1 worker / plain loop\s+([\d.]+)x", ">= 1.3"),
            Figure(
                "convert, 1 worker / min(decode, write)",
                r"affordhub 1 worker / min\(decode, write\)\s+([\d.]+)",
                ">= 0.9",
            ),
            Figure("convert, 2 workers / 1 worker", r"2 workers / 1 worker\s+([\d.]+)x", ">= 1.0"),
        ),
    ),
    Benchmark(
        "interaction",
        ("--episodes", "20", "--workers", "2", "--out", "{tmp}/interaction.jsonl", "--summary", "{tmp}/summary.json"),
        (
            "--episodes",
            "1",
            "--workers",
            "1",
            "--scenes",
            "push",
            "--out",
            "{tmp}/interaction.jsonl",
            "--summary",
            "{tmp}/summary.json",
        ),
        limit_s=120,
        figures=(
            Figure("position-mode uniform push: episodes moving an object (%)", r"of episodes: (\d+) %", ">= 20"),
            Figure("final frames showing every object, lowest cell (%)", r"lowest cell (\d+) %", ">= 95"),
        ),
    ),
    Benchmark(
        "table2_rows",
        (
            "--budget",
            "small",
            "--methods",
            "oracle,none",
            "--seeds",
            "1",
            "--episodes",
            "20",
            "--episodes-per-round",
            "10",
        ),
        (
            "--budget",
            "small",
            "--methods",
            "none",
            "--seeds",
            "1",
            "--episodes",
            "2",
            "--episodes-per-round",
            "1",
            "--workers",
            "1",
        ),
        limit_s=300,
        figures=(
            Figure("rows side by side / one at a time, speed-up", r"ratio \(speed-up\):\s+([\d.]+)x", ">= 1.0"),
            Figure("identical tables (1: yes)", r"identical tables:\s+(True|False)", ">= 1"),
        ),
    ),
    Benchmark(
        "gpu", ("--out", "{out}"), ("--out", "{out}"), limit_s=600, own_record=True
    ),  # exits at once without a GPU
    Benchmark("code_flicker", skip="needs a trained VQ-VAE and a dataset (--model, --dataset): it measures models"),
    Benchmark("goal_ablation", skip="needs trained goal models (--row NAME PATH): it measures models"),
)


def figures_of(benchmark: Benchmark, output: str) -> list[Metric]:
    """The figures `benchmark` printed in `output` (a figure it did not print has the value None)."""
    metrics = [Metric(m["name"], float(m["value"]), m["target"]) for m in RESULT_LINE.finditer(output)]
    for figure in benchmark.figures:
        found = re.search(figure.pattern, output)
        value = None
        if found is not None:
            text = found.group(1)
            value = {"True": 1.0, "False": 0.0}[text] if text in ("True", "False") else float(text)
        metrics.append(Metric(figure.name, value, figure.target))
    return metrics


def run(benchmark: Benchmark, tiny: bool, out: Path) -> list[Metric]:
    """Run one benchmark in its own process and write its result files; returns its figures."""
    arguments = benchmark.tiny if tiny else benchmark.arguments
    command = " ".join(["python", f"benchmarks/{benchmark.name}.py", *arguments])
    load_before = load_average()
    if benchmark.skip:  # a skipped benchmark writes nothing: its earlier results stay
        print(f"[{benchmark.name}] skipped: {benchmark.skip}", flush=True)
        return []
    print(f"[{benchmark.name}] {command}", flush=True)
    environment = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}
    environment["PYTHONPATH"] = os.pathsep.join(filter(None, [str(HERE.parent), environment.get("PYTHONPATH")]))
    with tempfile.TemporaryDirectory(prefix=f"affordhub-bench-{benchmark.name}-") as scratch:
        argv = [
            sys.executable,
            str(HERE / f"{benchmark.name}.py"),
            *(a.format(tmp=scratch, out=out) for a in arguments),
        ]
        started = time.perf_counter()
        # its own process group: a benchmark past its limit is stopped with the worker processes it started
        process = subprocess.Popen(
            argv,
            cwd=HERE.parent,
            env=environment,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        try:
            stdout, stderr = process.communicate(timeout=benchmark.limit_s)
            status = "ok" if process.returncode == 0 else f"failed (exit {process.returncode})"
            if process.returncode != 0 and len(stderr.strip().splitlines()) == 1 and not stdout.strip():
                status = f"skipped: {stderr.strip()}"  # a one-line refusal, e.g. gpu.py without a GPU
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            stdout, stderr = process.communicate()
            status = f"timed out after {benchmark.limit_s} s"
        output = stdout + stderr
        wall = time.perf_counter() - started
    print(f"[{benchmark.name}] {status} in {wall:.0f} s", flush=True)
    if status.startswith("skipped"):
        return []
    metrics = figures_of(benchmark, output)
    if not (benchmark.own_record and status == "ok"):
        write_result(out, benchmark.name, command, metrics, output, load_before, wall, status=status)
    return metrics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=HERE.parent / "docs" / "results" / "benchmarks")
    parser.add_argument("--only", default="", help="comma-separated benchmark names (default: all)")
    parser.add_argument("--tiny", action="store_true", help="toy sizes: checks that each benchmark runs")
    args = parser.parse_args()
    chosen = [b for b in BENCHMARKS if not args.only or b.name in args.only.split(",")]
    unknown = set(filter(None, args.only.split(","))) - {b.name for b in BENCHMARKS}
    if unknown:
        parser.error(f"unknown benchmarks {sorted(unknown)}; choose from {', '.join(b.name for b in BENCHMARKS)}")
    started, load_before = time.perf_counter(), load_average()
    rows = [(b.name, metric) for b in chosen for metric in run(b, args.tiny, args.out)]
    table = metrics_table(rows)
    wall = time.perf_counter() - started
    summary = {
        "machine": machine(),
        "load_average_before": load_before,
        "load_average_after": load_average(),
        "wall_s": round(wall, 1),
        "sizes": "tiny" if args.tiny else "make bench",
        "figures": [
            {"benchmark": name, "name": m.name, "value": m.value, "target": m.target, "met": m.met} for name, m in rows
        ],
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    host = summary["machine"]
    (args.out / "summary.md").write_text(
        "\n".join(
            [
                "# Benchmarks",
                "",
                f"`python benchmarks/run_all.py{' --tiny' if args.tiny else ''}`, {host['date']}, {host['cores']} cores, "
                f"load average before {' '.join(map(str, load_before))}, after "
                f"{' '.join(map(str, summary['load_average_after']))}; {wall / 60:.1f} min. Each benchmark's output and "
                "machine: `<name>.md`.",
                "",
                *table,
            ]
        )
        + "\n"
    )
    print("\n" + "\n".join(table))
    print(f"\n{wall / 60:.1f} min; results in {args.out}/")


if __name__ == "__main__":
    main()
