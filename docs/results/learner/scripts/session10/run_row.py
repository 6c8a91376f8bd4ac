"""Session 10: one exploration row (explore + relabelled BC, then Table II's evaluation, 25 trials per test goal)
-> $SCRATCH/NAME/row.json. Session 7's `run_row.py` setting (keypoint_state head, chunks of 4, step noise 0.5,
random-waypoint probability 0.5, 300 episodes, 200 BC updates per 10) with `--waypoint-targets` from WAYPOINTS.

    python run_row.py NAME GOALS      (from a code snapshot, PYTHONPATH set to it; resumable)

Environment: SCRATCH (/work/s10), ENCODER, WAYPOINTS (goal), EPISODES (300), UPDATES per round (200), EPS (0.5),
NOISE_STD (0.5), BC_TUPLES (all), SEED (0), TRIALS per test goal (25).
"""

import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

from affordhub.exploration.report import exploration_statistics

SCRATCH = Path(os.environ.get("SCRATCH", "/work/s10"))
ENCODER = os.environ.get("ENCODER", "/work/s10/encoder_untrained")
EVAL = Path(__file__).parent.parent / "session6" / "eval_policy.py"


def main(name: str, goals: str) -> None:
    run = SCRATCH / name
    env = os.environ.get
    command = [
        "affordhub", "explore", "--goals", goals, "--encoder", ENCODER, "--head", "keypoint_state",
        "--action-chunk", "4", "--episodes", env("EPISODES", "300"), "--episodes-per-round", "10",
        "--updates-per-round", env("UPDATES", "200"), "--batch-size", "128", "--noise-std", env("NOISE_STD", "0.5"),
        "--noise-mode", "step", "--random-waypoint-prob", env("EPS", "0.5"),
        "--waypoint-targets", env("WAYPOINTS", "goal"), "--bc-tuples", env("BC_TUPLES", "all"),
        "--relabel", "final", "--seed", env("SEED", "0"), "--workers", "1", "--no-dataset", "--no-progress",
        "--out", str(run),
    ]  # fmt: skip
    resume = ["--resume"] if (run / "run.json").is_file() else []
    load_before = os.getloadavg()
    started = time.time()
    if not (run / "policy").is_dir() or resume:
        subprocess.run([sys.executable, "-m", "affordhub.cli", *command[1:], *resume], check=True)
    explore_s = round(time.time() - started)
    load_after = os.getloadavg()
    trials = env("TRIALS", "25")
    subprocess.run([sys.executable, str(EVAL), str(run / "policy"), str(run)], check=True,
                   env={**os.environ, "TRIALS": trials})  # fmt: skip
    history = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    row = {
        "command": shlex.join(command) + f"; TRIALS={trials} python {EVAL} {run}/policy {run}",
        "explore_and_train_s": explore_s,
        "resumed": bool(resume),
        "load_before": load_before,
        "load_after": load_after,
        "bc_updates": len(history) * int(env("UPDATES", "200")),
        "bc_loss_first": history[0]["bc_loss"],
        "bc_loss_last": history[-1]["bc_loss"],
        "exploration_statistics": exploration_statistics(run),
        "evaluation": json.loads((run / "result.json").read_text()),
    }
    (run / "row.json").write_text(json.dumps(row, indent=1))
    print(json.dumps(row, indent=1))


if __name__ == "__main__":
    main(*sys.argv[1:])
