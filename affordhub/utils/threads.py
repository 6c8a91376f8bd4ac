"""How many math threads torch uses: the cores this process may run on that other work is not using.

torch's intra-op threads are OpenMP threads, one per core by default, and each one that waits at a barrier spins
on its core. When another process takes one of the cores, the descheduled thread holds up every other one, which
burns its core spinning, so training slows many times more than the share of the machine it lost
(`benchmarks/train_threads.py` measures it). Two things keep a busy machine's slowdown in proportion:

- threads = the usable cores (affinity, and the cgroup's CPU quota) minus the 1-minute load average, at least 1;
- `OMP_WAIT_POLICY=PASSIVE`: a waiting thread sleeps instead of spinning, for load that arrives later.

Both are set only where the user has not set `OMP_NUM_THREADS` / `OMP_WAIT_POLICY` themselves, and the wait
policy only takes effect when set before torch is imported (the `affordhub` command does it first thing).
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

CGROUP_CPU_MAX = Path("/sys/fs/cgroup/cpu.max")


def usable_cores() -> int:
    """The cores this process may run on: its CPU affinity, capped by a cgroup v2 CPU quota if one is set."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    try:
        quota, period = CGROUP_CPU_MAX.read_text().split()
        if quota != "max":
            cores = min(cores, max(1, math.ceil(int(quota) / int(period))))
    except (OSError, ValueError):
        pass
    return cores


def free_cores() -> int:
    """The usable cores minus the work already running on the machine (the 1-minute load average), at least 1."""
    cores = usable_cores()
    try:
        load = os.getloadavg()[0]
    except OSError:
        return cores
    return max(1, min(cores, math.floor(cores - load + 0.5)))


def use_free_cores() -> int:
    """Set torch's math threads to `free_cores()` and OpenMP's waiting threads to sleep, unless the user set
    `OMP_NUM_THREADS` / `OMP_WAIT_POLICY`; returns the thread count torch will use. Call it before torch is
    imported (the wait policy is read then); afterwards it still sets the thread count."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    if "OMP_NUM_THREADS" in os.environ:
        return int(os.environ["OMP_NUM_THREADS"]) if os.environ["OMP_NUM_THREADS"].isdigit() else 1
    threads = free_cores()
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(threads)
    else:
        os.environ["OMP_NUM_THREADS"] = str(threads)
    return threads
