"""The same command on the same input and seed writes the same files.

Each file is compared by its canonical content (`output_digest.py`: parquet values, decoded video frames,
tensors, JSON without wall-clock times), file for file, between two runs into different folders;
`tests/compare_outputs.py` compares the same digests between two checkouts.
"""

import random

import numpy as np
import pytest
import torch
from output_digest import folder_digests
from test_train_loop import make_squares_dataset

from affordhub.cli import main
from dataset_builders.samples import make_ssv2_sample

TINY_MODEL = [
    *("--set", "vq_hidden_channels=16", "--set", "vq_res_channels=8"),
    *("--set", "codebook_size=32", "--set", "codebook_dim=8"),
]
TINY_PRIOR = [
    *("--set", "prior_n_layer=1", "--set", "prior_n_embd=32"),
    *("--set", "prior_n_head=2", "--set", "prior_ffn_dim=64"),
]


def run(args: list[str]) -> None:
    """Run one `affordhub` command in this process, from the same global random state every time."""
    random.seed(0)  # the checkpoints' training_state holds Python's and numpy's generator states too
    np.random.seed(0)
    torch.manual_seed(0)
    torch.set_num_threads(1)  # one float reduction order (tests/conftest.py restores the count)
    assert main(args) == 0


def assert_same_digests(first: dict[str, str], second: dict[str, str], kinds: set[str]) -> None:
    assert first.keys() == second.keys()
    assert kinds <= {name.rsplit(".", 1)[-1] for name in first}, "the digests cover these kinds of file"
    differ = sorted(name for name in first if first[name] != second[name])
    assert not differ, f"files whose content differs between two identical runs: {differ}"


@pytest.fixture(scope="module")
def ssv2(tmp_path_factory):
    root = tmp_path_factory.mktemp("ssv2")
    return make_ssv2_sample(root / "seed0", num_videos=3), make_ssv2_sample(root / "seed1", num_videos=3, seed=1)


def convert(src, out) -> dict[str, str]:
    run(["convert", "ssv2", str(src), str(out), "--size", "32", "--no-progress"])
    return folder_digests(out)


def test_convert_writes_the_same_dataset_twice(ssv2, tmp_path):
    first, second = convert(ssv2[0], tmp_path / "a" / "out"), convert(ssv2[0], tmp_path / "b" / "out")
    assert_same_digests(first, second, {"parquet", "mp4", "json", "jsonl", "md"})
    # the digests see the content: other frames (the sample's other seed) change the video and the stats
    other = convert(ssv2[1], tmp_path / "c" / "out")
    assert other.keys() == first.keys()
    assert {name for name in first if first[name] != other[name]} >= {
        "videos/observation.image/chunk-000/file-000.mp4",
        "meta/stats.json",
    }


def test_train_writes_the_same_checkpoints_twice(tmp_path):
    squares = make_squares_dataset(tmp_path / "squares", episodes=4, length=8, size=32)
    common = ["--dataset", str(squares), "--batch-size", "4", "--image-size", "32", "--min-gap", "0.2"]
    common += ["--steps", "2", "--no-progress", *TINY_MODEL]
    digests = []
    for name in ("a", "b"):
        run(["train", "vqvae", *common, "--out", str(tmp_path / name / "vq")])
        digests.append(folder_digests(tmp_path / name / "vq"))
    assert_same_digests(*digests, {"safetensors", "json", "jsonl", "png"})
    assert "policy/model.safetensors" in digests[0]
    # a run of another seed trains other weights, which the digest sees
    run(["train", "vqvae", *common, "--seed", "1", "--out", str(tmp_path / "seed1")])
    assert folder_digests(tmp_path / "seed1")["policy/model.safetensors"] != digests[0]["policy/model.safetensors"]


def test_train_prior_and_eval_write_the_same_files_twice(tmp_path):
    squares = make_squares_dataset(tmp_path / "squares", episodes=4, length=8, size=32)
    common = ["--dataset", str(squares), "--batch-size", "4", "--image-size", "32", "--min-gap", "0.2"]
    common += ["--steps", "2", "--no-progress", *TINY_MODEL]
    run(["train", "vqvae", *common, "--out", str(tmp_path / "vq")])
    prior, evaluation = [], []
    for name in ("a", "b"):
        run(["train", "prior", "--vqvae", str(tmp_path / "vq"), *common, *TINY_PRIOR, "--out", str(tmp_path / name)])
        prior.append(folder_digests(tmp_path / name))
        eval_args = ["eval", "--policy", "scripted", "--tasks", "push", "--episodes", "1", "--videos", "1"]
        run([*eval_args, "--no-progress", "--out", str(tmp_path / name / "eval")])
        evaluation.append(folder_digests(tmp_path / name / "eval"))
    assert_same_digests(*prior, {"safetensors", "json", "jsonl", "png"})
    assert_same_digests(*evaluation, {"json", "md", "mp4", "png"})
