"""Staged runs: a run made of named stages, each recorded in a state file when it completes, so that a resumed
run reuses the stages done and runs the rest (`affordhub demo`, `affordhub experiment table2`).

    state = RunState.load(out, "demo_state.json")
    run_stage(state, "vqvae", "train the VQ-VAE", lambda: {"checkpoint": ...})  # a dict of JSON values
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from affordhub.utils.files import write_json_atomic


@dataclass
class RunState:
    """Which stages have completed, with what each produced; persisted as one JSON file in the run's folder."""

    path: Path
    stages: dict[str, dict[str, Any]] = field(default_factory=dict)

    @classmethod
    def load(cls, out: Path, filename: str) -> RunState:
        """Read the state of an earlier run in OUT (empty when there is none)."""
        path = out / filename
        stages = json.loads(path.read_text())["stages"] if path.exists() else {}
        return cls(path=path, stages=stages)

    def record(self, stage: str, result: dict[str, Any]) -> None:
        """Mark `stage` complete, atomically (a crash never leaves a half-written state file)."""
        self.stages[stage] = result
        write_json_atomic(self.path, {"stages": self.stages}, indent=2)


def timed_stage(function: Callable[..., dict[str, Any]], *arguments) -> dict[str, Any]:
    """`function(*arguments)`'s result with its wall time as "seconds" (picklable: a pool worker can run it)."""
    start = time.perf_counter()
    result = function(*arguments)
    result["seconds"] = round(time.perf_counter() - start, 1)
    return result


def run_stage(state: RunState, name: str, title: str, fn: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """Run one stage unless an earlier run completed it; print its title and wall time."""
    if name in state.stages:
        print(f"[{name}] {title}: done in an earlier run, reused")
        return state.stages[name]
    print(f"\n[{name}] {title}")
    result = timed_stage(fn)
    state.record(name, result)
    print(f"[{name}] finished in {result['seconds']:.0f} s")
    return result
