"""Session 8: session 7's exploration row (explore + relabelled BC, then Table II's evaluation, 25 trials per test
goal) with BC on the contact tuples only, then session 7's closed-loop diagnostics -> $SCRATCH/NAME/row.json.

    python run_row.py NAME GOALS [THRESHOLD_M] [WINDOW]     (run from the worktree root, PYTHONPATH=$PWD; resumable)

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

SCRATCH = Path(os.environ.get("SCRATCH", "/work/scratch_contact8"))
ENCODER = os.environ.get("ENCODER", "/work/scratch_learner6/encoder_untrained")
HERE = Path(__file__).parent


def main(name: str, goals: str, threshold: str = "0.005", window: str = "0") -> None:
    run = SCRATCH / name
    command = [
        "affordhub", "explore", "--goals", goals, "--encoder", ENCODER, "--head", "keypoint_state",
        "--action-chunk", "4", "--episodes", os.environ.get("EPISODES", "300"), "--episodes-per-round", "10",
        "--updates-per-round", os.environ.get("UPDATES", "200"), "--batch-size", "128",
        "--noise-std", os.environ.get("NOISE_STD", "0.5"), "--noise-mode", os.environ.get("NOISE_MODE", "step"),
        "--random-waypoint-prob", os.environ.get("EPS", "0.5"), "--relabel", "final", "--bc-tuples", "contact",
        "--contact-threshold", threshold, "--contact-window", window, "--seed", "0",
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
    closed = subprocess.run([sys.executable, str(HERE.parent / "session7" / "closed_loop.py"), str(run / "policy"),
                             "5"], check=True, capture_output=True, text=True)  # fmt: skip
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
        "bc_contact_tuples_last": history[-1]["bc_contact_tuples"],
        "first_round_with_contact_tuples": next((r["round"] for r in history if r["bc_contact_tuples"]), None),
        "exploration_statistics": exploration_statistics(run),
        "evaluation": json.loads((run / "result.json").read_text()),
        "closed_loop": json.loads(closed.stdout),
    }
    (run / "row.json").write_text(json.dumps(row, indent=1))
    print(json.dumps(row, indent=1))


if __name__ == "__main__":
    main(*sys.argv[1:])
