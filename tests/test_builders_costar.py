"""CoSTAR builder: h5f files with the real key set, outcome filters, JPEG colour order, broken files."""

import json

import h5py
import numpy as np
import pytest
from test_builders_helpers import assert_scene_layout, episode_frames, open_dataset

from dataset_builders.costar import CostarOptions, CostarSource, outcome_of
from dataset_builders.samples import make_costar_sample
from dataset_builders.writer import ConvertOptions, convert


@pytest.fixture(scope="module")
def costar_root(tmp_path_factory):
    return make_costar_sample(
        tmp_path_factory.mktemp("costar") / "v0.4",
        num_success=2,
        num_task_failure=1,
        num_error_failure=1,
        num_frames=5,
        broken=True,
    )


def test_outcome_names():
    assert outcome_of("x_example000001.success.h5f") == "success"
    assert outcome_of("x_example000002.failure.h5f") == "task_failure"
    assert outcome_of("x_example000003.error.failure.h5f") == "error_failure"
    assert outcome_of("x.error.failure.falsely_appears_correct.h5f") == "error_failure"


@pytest.mark.parametrize(
    ("outcome", "items", "episodes"),
    [
        ("success", 4, 2),
        ("failure", 2, 1),
        ("all", 6, 3),
    ],  # broken files are 'success'-named; the error failure has 0 frames
)
def test_outcome_filter(costar_root, outcome, items, episodes):
    source = CostarSource(costar_root, CostarOptions(outcome=outcome))
    listed = source.list_items()
    assert len(listed) == items
    assert sum(1 for item in listed for _ in _episodes_or_nothing(source, item)) == episodes


def _episodes_or_nothing(source, item):
    from dataset_builders.base import SourceError

    try:
        return list(source.read_item(item))
    except SourceError:
        return []


def test_conversion_content_state_and_skips(costar_root, tmp_path):
    report = convert(
        CostarSource(costar_root, CostarOptions(outcome="all")), tmp_path / "out", ConvertOptions(progress=False)
    )
    assert report.episodes_written == 3 and report.frames_written == 15 and report.fps == 10
    reasons = sorted(entry["reason"].split(" (")[0] for entry in report.skipped)
    assert reasons == [
        "0 frames",
        "frame 0 cannot be decoded: not a decodable JPEG or PNG image",
        "unreadable HDF5 file",
    ]
    dataset = open_dataset(tmp_path / "out")
    assert dataset.meta.features["observation.state"]["names"] == ["x", "y", "z", "qx", "qy", "qz", "qw", "gripper"]
    assert "action" not in dataset.meta.features
    for episode in range(dataset.num_episodes):
        assert_scene_layout(episode_frames(dataset, episode))  # JPEG decoded as RGB, not cv2's BGR
    provenance = [
        json.loads(line) for line in (tmp_path / "out" / "meta" / "provenance.jsonl").read_text().splitlines()
    ]
    assert [p["outcome"] for p in provenance] == ["success", "success", "task_failure"]
    assert all(p["subset"] == "blocks_only" for p in provenance)
    assert [p["split"] for p in provenance] == ["train", "train", None]  # from the success_only split lists
    assert provenance[0]["actions"] == ["grab_blue", "grab_green"]
    with h5py.File(costar_root / provenance[0]["source_file"]) as data:
        expected = np.concatenate([data["pose"][()], data["gripper"][()][:, None]], axis=1).astype(np.float32)
    episode = dataset.meta.episodes[0]
    state = np.stack(
        [
            dataset[i]["observation.state"].numpy()
            for i in range(episode["dataset_from_index"], episode["dataset_to_index"])
        ]
    )
    np.testing.assert_allclose(state, expected, rtol=1e-6)
