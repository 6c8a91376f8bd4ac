"""Issue 44 (4): SSv2 ids go through one validated parser; annotation files are validated whole before OUT holds
anything."""

import json
import time

import numpy as np
import pytest
from hostile_inputs import deeply_nested_json, nonsense_annotations

from affordhub.cli import main
from dataset_builders.samples import draw_scene, make_ssv2_sample, write_vp9_webm
from dataset_builders.ssv2 import parse_video_id, video_id_order

TRAIN = "annotations/something-something-v2-train.json"


@pytest.mark.parametrize(
    "value", ["²", "٣", "1²", "..", ".hidden", "a/b", "7\n", "", "x" * 129, True, -1, 1.5, None, [7]]
)
def test_the_id_parser_refuses_what_is_not_a_plain_ascii_name(value):
    with pytest.raises(ValueError, match="is not a plain name"):
        parse_video_id(value)


def test_the_id_parser_and_order_keep_real_ids():
    assert [parse_video_id(v) for v in (7, "7", "clip_01.a")] == ["7", "7", "clip_01.a"]
    assert sorted(["10", "²", "9", "b", "a"], key=video_id_order) == ["9", "10", "a", "b", "²"]


def test_a_unicode_digit_id_is_a_skip_not_a_lost_conversion(tmp_path):
    root = make_ssv2_sample(tmp_path / "root", num_videos=3, num_frames=4)
    entries = json.loads((root / TRAIN).read_text())
    (root / TRAIN).write_text(json.dumps([*entries, {**entries[0], "id": "²"}]))
    labels_path = root / "annotations" / "something-something-v2-labels.json"
    labels = json.loads(labels_path.read_text())
    labels_path.write_text(json.dumps({**labels, "Dropping something": "²"}))
    (root / TRAIN).write_text(
        json.dumps(
            [*json.loads((root / TRAIN).read_text()), {**entries[0], "id": "77", "template": "Dropping something"}]
        )
    )
    videos = root / "20bn-something-something-v2"
    write_vp9_webm(videos / "77.webm", np.stack([draw_scene(240, 320, t, 4) for t in range(4)]), fps=12)
    (videos / "³.webm").write_bytes((videos / "77.webm").read_bytes())  # an orphan named with a digit sign
    out = tmp_path / "out"
    assert main(["convert", "ssv2", str(root), str(out), "--image-format", "png", "--no-progress"]) == 0
    report = json.loads((out / "meta" / "conversion_report.json").read_text())
    reasons = {entry["item"]: entry["reason"] for entry in report["skipped"]}
    assert "'²' is not a plain name" in reasons["²"] and "not a plain name" in reasons["³"]
    assert "to '²', not a class index" in reasons["77"]
    assert report["episodes_written"] == 2 and not (out / ".affordhub_work").exists()


@pytest.mark.parametrize("split", ["validation", "train", "labels"])
def test_deeply_nested_annotation_json_is_a_one_line_error(tmp_path, capsys, split):
    root = make_ssv2_sample(tmp_path / "root", num_videos=3, num_frames=4)
    (root / f"annotations/something-something-v2-{split}.json").write_bytes(deeply_nested_json())
    code = main(["convert", "ssv2", str(root), str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "nested too deep" in err and f"v2-{split}.json" in err
    assert not (tmp_path / "out").exists()


def test_nonsense_entries_are_refused_before_out_holds_anything(tmp_path, capsys):
    root = make_ssv2_sample(tmp_path / "root", num_videos=3, num_frames=4)
    (root / TRAIN).write_bytes(nonsense_annotations(300_000))
    (tmp_path / "out").mkdir()  # an existing empty OUT stays empty
    started = time.monotonic()
    code = main(["convert", "ssv2", str(root), str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "more than 100 malformed entries: not SSv2 annotations" in err
    assert list((tmp_path / "out").iterdir()) == [] and time.monotonic() - started < 60
