"""A benchmark's result files: `<out>/<name>.json` and `<out>/<name>.md`, each with the machine it ran on (cores,
load average before and after, library versions, the date), the metrics against their targets and the output.

    from record import Metric, machine, write_result
    write_result(out, "sample", command, [Metric("ours / GPT-2 time", 0.42, "<= 0.5")], output, load_before, wall_s)
"""

from __future__ import annotations

import datetime
import json
import os
import platform
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path

LIBRARIES = ("torch", "numpy", "mujoco", "lerobot", "av", "transformers", "accelerate", "datatrove")


@dataclass(frozen=True)
class Metric:
    """One figure of a benchmark, and its target as "<= 1.3" or ">= 0.7" ("" when it has none)."""

    name: str
    value: float | None  # None: the benchmark did not print it
    target: str = ""

    @property
    def met(self) -> bool | None:
        """Whether the value meets the target (None without a value or a target)."""
        if self.value is None or not self.target:
            return None
        sign, bound = self.target.split()
        return self.value <= float(bound) if sign == "<=" else self.value >= float(bound)


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages."""
    return [round(x, 2) for x in os.getloadavg()]


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def machine() -> dict:
    """The machine and software a result was measured on."""
    versions = {}
    for library in LIBRARIES:
        try:
            versions[library] = metadata.version(library)
        except metadata.PackageNotFoundError:
            versions[library] = None
    return {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "cores": os.cpu_count(),
        "cores_available": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "cpu": _cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "libraries": versions,
    }


def _value(value: float | None) -> str:
    return "-" if value is None else f"{value:.3g}"


def _met(metric: Metric) -> str:
    return {True: "yes", False: "no", None: "-"}[metric.met]


def metrics_table(rows: list[tuple[str, Metric]]) -> list[str]:
    """Markdown lines: one row per (benchmark, metric) with its value, target and whether it is met."""
    lines = ["| benchmark | figure | value | target | met |", "|---|---|---|---|---|"]
    for name, metric in rows:
        lines.append(f"| {name} | {metric.name} | {_value(metric.value)} | {metric.target or '-'} | {_met(metric)} |")
    return lines


def write_result(
    out: str | Path,
    name: str,
    command: str,
    metrics: list[Metric],
    output: str,
    load_before: list[float],
    wall_s: float,
    status: str = "ok",
) -> tuple[Path, Path]:
    """Write `<out>/<name>.json` and `<out>/<name>.md`; returns their paths. `status`: "ok", or why it did not run
    or finish (a skip, a failure, a time-out)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    document = {
        "benchmark": name,
        "command": command,
        "status": status,
        "wall_s": round(wall_s, 1),
        "machine": machine(),
        "load_average_before": load_before,
        "load_average_after": load_average(),
        "metrics": [{**asdict(m), "met": m.met} for m in metrics],
        "output": output,
    }
    json_path, md_path = out / f"{name}.json", out / f"{name}.md"
    json_path.write_text(json.dumps(document, indent=2) + "\n")
    host = document["machine"]
    libraries = ", ".join(f"{k} {v}" for k, v in host["libraries"].items() if v)
    lines = [
        f"# Benchmark `{name}`",
        "",
        f"Command: `{command}`",
        "",
        f"Status: {status}; wall time {wall_s:.0f} s; measured {host['date']} on {host['cores']} cores "
        f"({host['cores_available']} available to it; {host['cpu']}), load average (1, 5, 15 min) before "
        f"{' '.join(map(str, load_before))}, after {' '.join(map(str, document['load_average_after']))}.",
        "",
        f"Python {host['python']}, {libraries}.",
        "",
        *metrics_table([(name, m) for m in metrics]),
        "",
        "Output:",
        "",
        "```",
        output.rstrip(),
        "```",
    ]
    md_path.write_text("\n".join(lines) + "\n")
    return json_path, md_path
