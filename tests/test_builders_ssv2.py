"""SSv2 builder: real VP9 webm fixtures in both layouts -> LeRobot datasets with content and provenance checked."""

import json

import pytest
from test_builders_helpers import assert_scene_layout, episode_frames, open_dataset

from dataset_builders.samples import make_ssv2_sample
from dataset_builders.ssv2 import SSv2Source
from dataset_builders.writer import ConvertOptions, convert


def ssv2_args(split="train"):
    from dataset_builders.ssv2 import SSv2Options

    return SSv2Options(split=split)


@pytest.fixture(scope="module")
def ssv2_20bn(tmp_path_factory):
    return make_ssv2_sample(tmp_path_factory.mktemp("ssv2") / "root", num_videos=6, layout="20bn", broken=True)


@pytest.fixture(scope="module")
def converted_train(ssv2_20bn, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "ssv2_train"
    report = convert(SSv2Source(ssv2_20bn, ssv2_args("train")), out, ConvertOptions(progress=False))
    return out, report


def test_train_split_counts_provenance_and_skips(converted_train):
    out, report = converted_train
    assert report.episodes_written == 4 and report.frames_written == 4 * 16
    reasons = {entry["path"].rsplit("/", 1)[-1]: entry["reason"] for entry in report.skipped}
    assert set(reasons) == {"9001.webm", "9002.webm", "9003.webm", "9004.webm"}
    assert "no annotation" in reasons["9003.webm"]
    assert "missing" in reasons["9004.webm"]
    assert "decod" in reasons["9001.webm"] and "decod" in reasons["9002.webm"]
    saved = json.loads((out / "meta" / "conversion_report.json").read_text())
    assert saved["episodes_written"] == 4 and len(saved["skipped"]) == 4 and saved["options"]["size"] == 64
    provenance = [json.loads(line) for line in (out / "meta" / "provenance.jsonl").read_text().splitlines()]
    assert [p["video_id"] for p in provenance] == ["1", "2", "3", "4"]
    assert [p["episode_index"] for p in provenance] == [0, 1, 2, 3]
    first, second = provenance[0], provenance[1]
    assert first["template"] == "Pushing [something] from left to right" and first["template_index"] == 93
    assert first["placeholders"] == ["a red block"] and first["label"] == "pushing a red block from left to right"
    assert second["template_index"] == 19 and second["placeholders"] == ["a red block", "a green block"]
    assert all(p["split"] == "train" and p["source"] == "ssv2" for p in provenance)
    card = (out / "README.md").read_text()
    assert card.startswith("---") and "- lerobot" in card and "- affordance" in card and "- ssv2" in card


def test_frames_are_rgb_square_and_ordered(converted_train):
    out, _ = converted_train
    dataset = open_dataset(out)
    assert dataset.meta.fps == 12 and list(dataset.meta.features["observation.image"]["shape"]) == [64, 64, 3]
    assert dataset.meta.features["observation.image"]["dtype"] == "video"
    assert "observation.state" not in dataset.meta.features and "action" not in dataset.meta.features
    for episode in range(dataset.num_episodes):
        frames = episode_frames(dataset, episode)
        assert frames.shape == (16, 64, 64, 3)
        assert_scene_layout(frames)
    assert dataset[0]["task"] == "pushing a red block from left to right"


def test_qualcomm_layout_test_split_uses_answers(tmp_path):
    root = make_ssv2_sample(tmp_path / "q", num_videos=6, layout="qualcomm")
    report = convert(
        SSv2Source(root, ssv2_args("test")),
        tmp_path / "out",
        ConvertOptions(progress=False, image_format="png", size=32, fps=6),
    )
    assert report.episodes_written == 1 and report.skipped == []
    provenance = json.loads((tmp_path / "out" / "meta" / "provenance.jsonl").read_text().splitlines()[0])
    assert provenance["video_id"] == "6" and provenance["split"] == "test" and provenance["label"] is None
    # id 6 uses the third template; test-answers.csv gives the bracket-less name, mapped back to its index
    assert provenance["template_index"] == 134
    dataset = open_dataset(tmp_path / "out")
    assert dataset.meta.features["observation.image"]["dtype"] == "image"
    frames = episode_frames(dataset, 0)
    assert frames.shape == (8, 32, 32, 3)  # 16 frames at 12 fps subsampled to 6 fps
    assert_scene_layout(frames)


def test_not_an_ssv2_root_is_a_clear_error(tmp_path):
    from dataset_builders.conversion import ConversionError

    (tmp_path / "src").mkdir()
    with pytest.raises(ConversionError, match="not an SSv2 root"):
        convert(SSv2Source(tmp_path / "src", ssv2_args()), tmp_path / "out", ConvertOptions(progress=False))
    assert not (tmp_path / "out").exists()  # nothing half-written: a second attempt is not refused
