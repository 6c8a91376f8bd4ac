"""`make bench`'s result files: the figures read from a benchmark's output, checked against their targets."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from record import Metric, write_result  # noqa: E402
from run_all import BENCHMARKS, figures_of  # noqa: E402


def test_figures_are_read_from_result_lines_and_target_lines():
    sample = next(b for b in BENCHMARKS if b.name == "sample")
    output = "noise\nresult: ours / GPT-2 time, paper batch 8: 0.420 (min 0.4, max 0.5, 5 repeats; target <= 0.5)\n"
    (figure,) = figures_of(sample, output)
    assert (figure.name, figure.value, figure.target, figure.met) == (
        "ours / GPT-2 time, paper batch 8",
        0.42,
        "<= 0.5",
        True,
    )
    env = next(b for b in BENCHMARKS if b.name == "env")
    wall, cpu = figures_of(env, "[wall] overhead ratio env / raw: 1.412x (target <= 1.3x)\n")
    assert (wall.value, wall.met) == (1.412, False)
    assert (cpu.value, cpu.met) == (None, None)  # not printed: no value, not counted as met or missed
    rows = next(b for b in BENCHMARKS if b.name == "table2_rows")
    assert [m.value for m in figures_of(rows, "ratio (speed-up):         1.30x\nidentical tables:  True")] == [1.3, 1.0]


def test_a_result_records_the_machine_and_its_figures(tmp_path):
    json_path, md_path = write_result(
        tmp_path, "toy", "python benchmarks/toy.py", [Metric("speed-up", 2.0, ">= 1.5")], "out\n", [1.0, 1.0, 1.0], 3.0
    )
    document = json.loads(json_path.read_text())
    assert document["metrics"] == [{"name": "speed-up", "value": 2.0, "target": ">= 1.5", "met": True}]
    assert document["machine"]["cores"] >= 1 and "torch" in document["machine"]["libraries"]
    assert len(document["load_average_after"]) == 3
    assert "| toy | speed-up | 2 | >= 1.5 | yes |" in md_path.read_text()
