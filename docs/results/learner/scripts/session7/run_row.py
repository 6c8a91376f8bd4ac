"""Session 7: one exploration row (explore + relabelled BC, then Table II's evaluation, 25 trials per test goal)
with the session's exploration noise -> $SCRATCH/NAME/row.json.

    python run_row.py NAME GOALS [RELABEL]        (run from the worktree root, PYTHONPATH=$PWD; resumable)

Settings from the environment: EPISODES (300), UPDATES per round (200; 10 episodes per round), NOISE_MODE (step),
NOISE_STD (0.5), EPS (random-waypoint probability, 0.5), TRIALS per test goal (25).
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
HERE = Path(__file__).parent


def main(name: str, goals: str, relabel: str = "final") -> None:
    run = SCRATCH / name
    command = [
        "affordhub", "explore", "--goals", goals, "--encoder", ENCODER, "--head", "keypoint_state",
        "--action-chunk", "4", "--episodes", os.environ.get("EPISODES", "300"), "--episodes-per-round", "10",
        "--updates-per-round", os.environ.get("UPDATES", "200"), "--batch-size", "128",
        "--noise-std", os.environ.get("NOISE_STD", "0.5"), "--noise-mode", os.environ.get("NOISE_MODE", "step"),
        "--random-waypoint-prob", os.environ.get("EPS", "0.5"), "--relabel", relabel, "--seed", "0",
        "--workers", "1", "--no-dataset", "--no-progress", "--out", str(run),
    ]  # fmt: skip
    resume = ["--resume"] if (run / "run.json").is_file() else []
    load_before = os.getloadavg()
    started = time.time()
    subprocess.run([sys.executable, "-m", "affordhub.cli", *command[1:], *resume], check=True)
    explore_s = round(time.time() - started)
    load_after = os.getloadavg()
    env = {**os.environ, "TRIALS": os.environ.get("TRIALS", "25")}
    subprocess.run([sys.executable, str(HERE.parent / "session6" / "eval_policy.py"), str(run / "policy"), str(run)],
                   check=True, env=env)  # fmt: skip
    history = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    row = {
        "command": shlex.join(command) + f"; TRIALS={env['TRIALS']} python scripts/session6/eval_policy.py "
        f"{run}/policy {run}",
        "explore_and_train_s": explore_s,
        "resumed": bool(resume),
        "load_before": load_before,
        "load_after": load_after,
        "bc_updates": sum(1 for _ in history) * int(os.environ.get("UPDATES", "200")),
        "bc_loss_first": history[0]["bc_loss"],
        "bc_loss_last": history[-1]["bc_loss"],
        "exploration_statistics": exploration_statistics(run),
        "evaluation": json.loads((run / "result.json").read_text()),
    }
    (run / "row.json").write_text(json.dumps(row, indent=1))
    print(json.dumps(row, indent=1))


if __name__ == "__main__":
    main(*sys.argv[1:])
