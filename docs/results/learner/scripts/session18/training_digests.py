"""Session 18: a small VQ-VAE and a prior trained 30 steps each on CPU; the digests of their weight files, to compare
two versions of the library.

    PYTHONPATH=LIBRARY python docs/results/learner/scripts/session18/training_digests.py OUT_DIR

Needs the repository's tests/ (its squares dataset maker); OUT_DIR must not exist.
"""

import hashlib
import random
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[5] / "tests"))
from test_train_loop import make_squares_dataset  # noqa: E402

from affordhub.cli import main  # noqa: E402

out = Path(sys.argv[1])
squares = make_squares_dataset(out / "squares", episodes=6, length=8, size=32)
common = ["--dataset", str(squares), "--batch-size", "8", "--image-size", "32", "--min-gap", "0.2", "--steps", "30"]
common += ["--no-progress", "--set", "vq_hidden_channels=16", "--set", "vq_res_channels=8"]
common += ["--set", "codebook_size=64", "--set", "codebook_dim=8"]
prior = ["--set", "prior_n_layer=1", "--set", "prior_n_embd=32", "--set", "prior_n_head=2", "--set", "prior_ffn_dim=64"]


def run(args: list[str]) -> None:
    random.seed(0)
    np.random.seed(0)
    torch.manual_seed(0)
    torch.set_num_threads(1)
    assert main(args) == 0


run(["train", "vqvae", *common, "--out", str(out / "vq")])
run(["train", "prior", "--vqvae", str(out / "vq"), *common, *prior, "--out", str(out / "prior")])
for weights in ("vq/policy/model.safetensors", "prior/policy/model.safetensors"):
    print(weights, hashlib.sha256((out / weights).read_bytes()).hexdigest())
