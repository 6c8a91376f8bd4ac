"""Compare what the `affordhub` commands write between two checkouts, e.g. before and after a refactor.

    git worktree add --detach /tmp/before <commit>
    python tests/compare_outputs.py /tmp/before .          # exit 0: every file has the same content

Each checkout runs, in a fresh process with its own code on PYTHONPATH, the same seeded tiny commands on the
same generated input (made once, by the first checkout): `convert ssv2`, `train vqvae`, `train prior` and
`eval --policy scripted`. The files are compared by canonical content (`output_digest.py`); the script prints,
per command, how many files it compared and which differ.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

TESTS_DIR = Path(__file__).resolve().parent
TINY = ["--set", "vq_hidden_channels=16", "--set", "vq_res_channels=8", "--set", "codebook_size=32"]
TINY += ["--set", "codebook_dim=8"]
TINY_PRIOR = ["--set", "prior_n_layer=1", "--set", "prior_n_embd=32", "--set", "prior_n_head=2"]
TINY_PRIOR += ["--set", "prior_ffn_dim=64"]


def run_commands(root: Path, tag: str) -> dict[str, dict[str, str]]:
    """Run the commands with the code on sys.path into `root/tag/`; returns command -> file -> digest."""
    import random

    import numpy as np
    import torch
    from output_digest import folder_digests

    from affordhub.cli import main

    def run(args: list[str]) -> None:
        random.seed(0)
        np.random.seed(0)
        torch.manual_seed(0)
        torch.set_num_threads(1)
        if main(args) != 0:
            raise SystemExit(f"{tag}: affordhub {' '.join(args)} failed")

    inputs = root / "inputs"
    if not inputs.exists():
        from test_train_loop import make_squares_dataset

        from dataset_builders.samples import make_ssv2_sample

        make_ssv2_sample(inputs / "ssv2", num_videos=6)
        make_squares_dataset(inputs / "squares", episodes=4, length=8, size=32)
    out = root / tag
    train = ["--dataset", str(inputs / "squares"), "--batch-size", "4", "--image-size", "32", "--min-gap", "0.2"]
    train += ["--steps", "2", "--no-progress", *TINY]
    commands = {
        "convert": ["convert", "ssv2", str(inputs / "ssv2"), str(out / "convert"), "--size", "32", "--no-progress"],
        "vq": ["train", "vqvae", *train, "--out", str(out / "vq")],
        "prior": ["train", "prior", "--vqvae", str(out / "vq"), *train, *TINY_PRIOR, "--out", str(out / "prior")],
        "eval": ["eval", "--policy", "scripted", "--tasks", "push", "--episodes", "1", "--videos", "1"],
    }
    commands["eval"] += ["--no-progress", "--out", str(out / "eval")]
    digests = {}
    for name, args in commands.items():
        run(args)
        digests[name] = folder_digests(out / name)
    return digests


def main() -> int:
    """Run both checkouts and print the differences; exit 1 when a file differs."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path, help="checkout whose outputs are the reference")
    parser.add_argument("after", type=Path, help="checkout to compare with it")
    parser.add_argument("--work", type=Path, help="folder for the runs (default: a temporary folder)")
    parser.add_argument("--run", nargs=2, metavar=("ROOT", "TAG"), help=argparse.SUPPRESS)  # the child process
    if "--run" in sys.argv:
        root, tag = sys.argv[sys.argv.index("--run") + 1 :][:2]
        (Path(root) / f"{tag}.json").write_text(json.dumps(run_commands(Path(root), tag)))
        return 0
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="compare_outputs_"))
    results = {}
    for tag, checkout in (("before", args.before), ("after", args.after)):
        env = {**os.environ, "PYTHONPATH": f"{checkout.resolve()}{os.pathsep}{TESTS_DIR}", "OMP_NUM_THREADS": "1"}
        env.setdefault("HF_HUB_OFFLINE", "1")
        done = subprocess.run(
            [sys.executable, __file__, "--run", str(work), tag], env=env, capture_output=True, text=True, check=False
        )
        if done.returncode != 0:
            print(done.stderr[-3000:], file=sys.stderr)
            return 2
        results[tag] = json.loads((work / f"{tag}.json").read_text())
    differ = False
    for name, before in results["before"].items():
        after = results["after"][name]
        changed = sorted(f for f in before.keys() | after.keys() if before.get(f) != after.get(f))
        differ |= bool(changed)
        print(f"{name}: {len(before)} files, {len(changed)} differ" + (f": {', '.join(changed)}" if changed else ""))
    print(f"runs in {work}")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
