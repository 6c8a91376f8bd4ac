"""Session 7: the base interaction rate of an untrained keypoint_state k=4 policy under each exploration-noise
setting, before any learning (`--updates-per-round 0`), from the explore run's own exploration statistics.

    python base_rate.py OUT_JSON [SETTING ...]     (run from the worktree root, PYTHONPATH=$PWD)

A setting is NAME=MODE:STD:EPS, e.g. step05=step:0.5:0; runs go to $SCRATCH/base_NAME (resumable: a finished run
is only re-read).
"""

import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

from affordhub.exploration.report import exploration_statistics

SCRATCH = Path(os.environ.get("SCRATCH", "/work/scratch_learner7"))
ENCODER = os.environ.get("ENCODER", "/work/scratch_learner6/encoder_untrained")
EPISODES = int(os.environ.get("EPISODES", "100"))
GOALS = os.environ.get("GOALS", "oracle")


def main(out_json: str, settings: list[str]) -> None:
    results = json.loads(Path(out_json).read_text()) if Path(out_json).is_file() else {}
    for setting in settings:
        name, spec = setting.split("=")
        mode, std, eps = spec.split(":")
        run = SCRATCH / f"base_{name}"
        command = [
            "affordhub", "explore", "--goals", GOALS, "--encoder", ENCODER, "--head", "keypoint_state",
            "--action-chunk", "4", "--episodes", str(EPISODES), "--episodes-per-round", "10",
            "--updates-per-round", "0", "--noise-std", std, "--noise-mode", mode, "--random-waypoint-prob", eps,
            "--seed", "0", "--workers", "1", "--no-dataset", "--no-progress", "--out", str(run),
        ]  # fmt: skip
        if name in results:
            continue
        load_before = os.getloadavg()
        started = time.time()
        subprocess.run([sys.executable, "-m", "affordhub.cli", *command[1:]], check=True)
        stats = exploration_statistics(run)
        results[name] = {
            "command": shlex.join(command),
            "noise_mode": mode,
            "noise_std": float(std),
            "random_waypoint_prob": float(eps),
            "wall_s": round(time.time() - started, 1),
            "load_before": load_before,
            "load_after": os.getloadavg(),
            "statistics": stats,
        }
        Path(out_json).write_text(json.dumps(results, indent=1))
        print(name, json.dumps(stats), flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
