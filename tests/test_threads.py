"""affordhub's choice of torch math threads: the free cores (affinity, cgroup quota, load) and a sleeping wait."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from affordhub.utils import threads


@pytest.fixture
def two_cores(monkeypatch, tmp_path):
    monkeypatch.setattr(threads.os, "sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.setattr(threads, "CGROUP_CPU_MAX", tmp_path / "no-cgroup")


@pytest.mark.parametrize(("load", "expected"), [(0.0, 2), (0.4, 2), (0.6, 1), (1.0, 1), (14.0, 1)])
def test_free_cores_leave_out_the_running_load(two_cores, monkeypatch, load, expected):
    monkeypatch.setattr(threads.os, "getloadavg", lambda: (load, load, load))
    assert threads.free_cores() == expected


def test_a_cgroup_quota_caps_the_usable_cores(monkeypatch, tmp_path):
    monkeypatch.setattr(threads.os, "sched_getaffinity", lambda pid: set(range(16)))
    quota = tmp_path / "cpu.max"
    monkeypatch.setattr(threads, "CGROUP_CPU_MAX", quota)
    quota.write_text("150000 100000\n")
    assert threads.usable_cores() == 2
    quota.write_text("max 100000\n")
    assert threads.usable_cores() == 16
    quota.write_text("garbage")
    assert threads.usable_cores() == 16


def run_python(code: str, **env) -> str:
    clean = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OMP_WAIT_POLICY")}
    clean["PYTHONPATH"] = str(Path(__file__).parents[1])
    result = subprocess.run([sys.executable, "-c", code], env=clean | env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout.strip()


def test_torch_starts_with_the_chosen_threads_and_a_sleeping_wait():
    code = (
        "import os\nfrom affordhub.utils.threads import free_cores, use_free_cores\n"
        "chosen = use_free_cores()\nimport torch\n"
        "assert torch.get_num_threads() == chosen, (torch.get_num_threads(), chosen)\n"
        "assert 1 <= chosen <= len(os.sched_getaffinity(0))\n"
        "print(os.environ['OMP_WAIT_POLICY'], os.environ['OMP_NUM_THREADS'] == str(chosen))"
    )
    assert run_python(code) == "PASSIVE True"
    # what the user sets is kept
    kept = "from affordhub.utils.threads import use_free_cores\nimport os\nprint(use_free_cores(), os.environ['OMP_WAIT_POLICY'])"
    assert run_python(kept, OMP_NUM_THREADS="3", OMP_WAIT_POLICY="ACTIVE") == "3 ACTIVE"
