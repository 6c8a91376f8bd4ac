"""Hub repo ids of LeRobot datasets as training sources, read offline from the local Hugging Face cache."""

import json

import huggingface_hub
import numpy as np
import pytest
import torch

from affordhub.cli import main as cli_main
from affordhub.data import FramePairDataset, PairGap
from affordhub.data.sources import resolve_dataset_root
from affordhub.utils.images import center_crop_resize

CAMERA = "observation.images.front"
SNAPSHOT = "c" * 40


def wide_frame(t: int) -> np.ndarray:
    """48x80 frame: red and blue bands at the sides (cropped away), a grey table with a square moving right."""
    frame = np.empty((48, 80, 3), np.uint8)
    frame[:] = (150, 150, 150)
    frame[:, :16] = (230, 30, 30)
    frame[:, -16:] = (30, 30, 230)
    frame[18:30, 18 + 2 * t : 30 + 2 * t] = (30, 200, 30)
    return frame


@pytest.fixture(scope="module")
def lerobot_home(tmp_path_factory):
    """$HF_LEROBOT_HOME whose hub cache holds `someone/wide_table` the way snapshot_download leaves it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    home = tmp_path_factory.mktemp("lerobot_home")
    repo = home / "hub" / "datasets--someone--wide_table"
    image = {"dtype": "image", "shape": (48, 80, 3), "names": ["height", "width", "channels"]}
    dataset = LeRobotDataset.create(
        repo_id="someone/wide_table",
        fps=10,
        root=repo / "snapshots" / SNAPSHOT,
        features={CAMERA: image},
        use_videos=False,
    )
    for _ in range(3):
        for t in range(12):
            dataset.add_frame({CAMERA: wide_frame(t), "task": "push the square"})
        dataset.save_episode()
    dataset.finalize()
    (repo / "refs").mkdir()
    (repo / "refs" / "v3.0").write_text(SNAPSHOT)
    return home


@pytest.fixture
def offline_cache(lerobot_home, monkeypatch):
    from lerobot.utils import constants

    assert huggingface_hub.constants.HF_HUB_OFFLINE  # conftest: no Hub call can happen
    monkeypatch.setattr(constants, "HF_LEROBOT_HOME", lerobot_home)
    return lerobot_home


def test_hub_repo_id_reads_from_the_cache_offline(offline_cache):
    root = resolve_dataset_root("someone/wide_table")
    assert root == offline_cache / "hub" / "datasets--someone--wide_table" / "snapshots" / SNAPSHOT
    pairs = FramePairDataset(["someone/wide_table"], camera_key=CAMERA, image_size=32, gap=PairGap.seconds(0.3, 0.5))
    item = pairs[0]
    assert item["observation.image"].shape == (3, 32, 32) and item["observation.goal_image"].shape == (3, 32, 32)
    assert 3 <= item["goal_frame_index"] - item["frame_index"] <= 5
    # centre crop as the builders do: the red and blue side bands are gone, the result matches their function
    expected = center_crop_resize(wide_frame(item["frame_index"]), 32).astype(np.float32) / 255
    assert np.abs(item["observation.image"].permute(1, 2, 0).numpy() - expected).max() < 1e-6
    assert item["observation.image"][0].max() < 0.7 and item["observation.image"][2].max() < 0.7


def test_missing_hub_dataset_and_camera_are_one_line_errors(offline_cache):
    with pytest.raises(FileNotFoundError, match="someone/absent: not a folder.*offline"):
        FramePairDataset(["someone/absent"], image_size=32)
    with pytest.raises(ValueError, match=r"no camera 'observation.image' \(its cameras: observation.images.front\)"):
        FramePairDataset(["someone/wide_table"], image_size=32)
    with pytest.raises(ValueError, match="pass image_size"):
        FramePairDataset(["someone/wide_table"], camera_key=CAMERA)


def test_affordhub_train_takes_a_hub_repo_id(offline_cache, tmp_path):
    from affordhub.policies.affordance import AffordancePolicy

    torch.set_num_threads(1)
    code = cli_main(
        [
            "train",
            "vqvae",
            "--dataset",
            "someone/wide_table",
            "--camera-key",
            CAMERA,
            "--steps",
            "2",
            "--batch-size",
            "2",
            "--min-gap",
            "0.3",
            "--image-size",
            "32",
            "--out",
            str(tmp_path / "vq"),
            "--no-progress",
        ]
    )
    assert code == 0
    policy = AffordancePolicy.from_pretrained(tmp_path / "vq" / "policy")
    assert (
        policy.config.image_key == CAMERA and policy.config.pair_min_gap_s == 0.3
    )  # the config says how pairs were cut
    assert json.loads((tmp_path / "vq" / "policy" / "training_metadata.json").read_text())["datasets"] == [
        "someone/wide_table"
    ]
    assert "someone/wide_table" in (tmp_path / "vq" / "policy" / "README.md").read_text().split("---")[1]
