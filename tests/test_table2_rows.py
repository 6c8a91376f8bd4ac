"""`experiment table2` runs rows side by side (`--rows-at-once`): the same table as one row at a time, and a killed
run's row workers stop with it, so that `--resume` gives the uninterrupted run's table."""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
import torch
from test_exploration import TINY, run_files

from affordhub.cli import main as cli_main
from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy

ROWS = ("oracle_seed0", "none_seed0")
SIDE_BY_SIDE = ("--rows-at-once", "2")  # each row in its own process; one at a time, they run in this one


@pytest.fixture(scope="module")
def encoder(tmp_path_factory) -> Path:
    """A tiny 64-px encoder (the simulator renders 64 px)."""
    folder = tmp_path_factory.mktemp("encoder") / "policy"
    torch.manual_seed(0)
    config = AffordanceConfig.from_preset("small", device="cpu", stage="prior", **{**TINY, "image_size": 64})
    AffordancePolicy(config).save_pretrained(folder)
    return folder


def table2_args(out: Path, encoder: Path, *extra: str) -> list[str]:
    return [
        "experiment",
        "table2",
        "--out",
        str(out),
        "--budget",
        "toy",
        "--model",
        str(encoder),
        "--methods",
        "oracle,none",
        "--episodes",
        "4",
        "--episodes-per-round",
        "2",
        "--workers",
        "1",
        "--no-progress",
        *extra,
    ]


def results(out: Path) -> dict:
    """What must not depend on how the rows ran: the table's rows, each row's buffer, weights and metrics."""
    document = json.loads((out / "table2.json").read_text())
    return {"rows": document["rows"], **{row: run_files(out / "runs" / f"explore_{row}") for row in ROWS}}


@pytest.fixture(scope="module")
def side_by_side(encoder, tmp_path_factory) -> Path:
    """The toy table with its two rows side by side."""
    out = tmp_path_factory.mktemp("t2") / "side_by_side"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert cli_main(table2_args(out, encoder, *SIDE_BY_SIDE)) == 0
    assert "2 rows at a time, 1 process(es) each" in printed.getvalue()
    return out


def test_rows_side_by_side_give_the_table_of_one_row_at_a_time(side_by_side, encoder, tmp_path, capsys):
    assert cli_main(table2_args(tmp_path / "one_at_a_time", encoder)) == 0
    assert "rows at a time" not in capsys.readouterr().out
    assert results(tmp_path / "one_at_a_time") == results(side_by_side)
    state = json.loads((side_by_side / "table2_state.json").read_text())["stages"]
    assert all(state[f"{stage}_{row}"]["seconds"] > 0 for stage in ("explore", "eval") for row in ROWS)


def test_a_killed_run_stops_its_row_workers_and_resumes_to_the_same_table(side_by_side, encoder, tmp_path):
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1]), "OMP_NUM_THREADS": "1"}
    process = subprocess.Popen(
        [sys.executable, "-m", "affordhub.cli", *table2_args(out, encoder, *SIDE_BY_SIDE)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    children = []
    try:
        deadline = time.time() + 300
        started = [out / "runs" / f"explore_{row}" / "run.json" for row in ROWS]
        while time.time() < deadline and not all(path.is_file() for path in started):
            time.sleep(0.05)
        assert all(path.is_file() for path in started), "the two rows never ran side by side"
        children = psutil.Process(process.pid).children(recursive=True)
        assert len(children) >= 2
        os.kill(process.pid, signal.SIGKILL)  # the run only: its row workers must notice and stop themselves
        process.wait()
        _, alive = psutil.wait_procs(children, timeout=20)
        assert not alive, f"row workers still running after their parent was killed: {alive}"
    finally:
        for child in [process, *children]:
            with contextlib.suppress(ProcessLookupError, psutil.NoSuchProcess):
                child.kill()
    assert not (out / "table2.json").exists()
    assert cli_main(table2_args(out, encoder, *SIDE_BY_SIDE, "--resume")) == 0
    assert results(out) == results(side_by_side)


def test_rows_at_once_must_be_positive(tmp_path, encoder, capsys):
    assert cli_main(table2_args(tmp_path / "t2", encoder, "--rows-at-once", "0")) == 2
    assert "--rows-at-once (0) must be >= 1" in capsys.readouterr().err
    assert not (tmp_path / "t2").exists()
