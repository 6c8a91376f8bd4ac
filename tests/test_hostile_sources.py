"""Hostile and malformed SSv2 / CoStar input is skipped with its reason or is a one-line error."""

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from hostile_inputs import jpeg_declaring_size

from affordhub.cli import main
from dataset_builders.samples import draw_scene, make_costar_sample, make_ssv2_sample, write_vp9_webm

ANNOTATIONS = "annotations/something-something-v2-{}.json"
PUSH = "Pushing [something] from left to right"


def read_report(out: Path) -> dict:
    return json.loads((out / "meta" / "conversion_report.json").read_text())


def skip_reasons(report: dict) -> dict[str, str]:
    return {entry["item"]: entry["reason"] for entry in report["skipped"]}


def add_train_entries(root: Path, entries: list) -> None:
    path = root / ANNOTATIONS.format("train")
    path.write_text(json.dumps(json.loads(path.read_text()) + entries))


def entry(video_id, **fields):
    return {
        "id": video_id,
        "label": "pushing a red block from left to right",
        "template": PUSH,
        "placeholders": ["a red block"],
        **fields,
    }


@pytest.fixture(scope="module")
def hostile_ssv2(tmp_path_factory):
    """An SSv2 root with 4 good train videos plus one hostile or malformed case per extra train entry."""
    base = tmp_path_factory.mktemp("ssv2")
    root = make_ssv2_sample(base / "root", num_videos=6, num_frames=12)
    videos = root / "20bn-something-something-v2"
    clip = np.stack([draw_scene(240, 320, t, 24) for t in range(24)])
    (base / "elsewhere").mkdir()
    write_vp9_webm(base / "elsewhere" / "7.webm", clip[:12], fps=12)  # outside SRC: must never be read
    write_vp9_webm(videos / "9200.webm", clip, fps=12)
    data = (videos / "9200.webm").read_bytes()
    (videos / "9200.webm").write_bytes(data[: int(len(data) * 0.6)])  # truncated: decodes about 11 of 24 frames
    write_vp9_webm(videos / "9201.webm", np.stack([draw_scene(480, 640, t, 4) for t in range(4)]), fps=12)  # 640x480
    for video_id in ("9202", "9203", "9204", "9205"):
        write_vp9_webm(videos / f"{video_id}.webm", clip[:6], fps=12)
    labels_path = root / ANNOTATIONS.format("labels")
    labels = json.loads(labels_path.read_text())
    labels_path.write_text(json.dumps({**labels, "Dropping something": {"index": 3}}))
    add_train_entries(
        root,
        [
            entry("../../elsewhere/7"),
            entry("9200"),
            entry("9201"),
            entry("9202", template=["Pushing [something]"]),
            entry("9203", placeholders="a red block"),
            entry("9204", label={"text": "pushing"}),
            entry("9205", template="Dropping [something]"),
            ["not", "an", "entry"],
        ],
    )
    return root


@pytest.fixture(scope="module")
def converted_hostile_ssv2(hostile_ssv2, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "ssv2"
    code = main(
        [
            "convert",
            "ssv2",
            str(hostile_ssv2),
            str(out),
            "--image-format",
            "png",
            "--no-progress",
            "--max-frame-pixels",
            "110000",
            "--workers",
            "2",
        ]
    )
    return code, out, read_report(out)


def test_ssv2_ids_must_be_plain_names(converted_hostile_ssv2):
    code, out, report = converted_hostile_ssv2
    assert code == 0 and report["episodes_written"] == 4  # the 4 good train videos
    reasons = skip_reasons(report)
    assert "not a plain name" in reasons["../../elsewhere/7"]
    provenance = (out / "meta" / "provenance.jsonl").read_text()
    assert "elsewhere" not in provenance


def test_ssv2_declared_frame_size_is_checked_against_the_option(converted_hostile_ssv2):
    _, _, report = converted_hostile_ssv2
    assert (
        "declared frame size 640x480 is above the limit of 110000 pixels (--max-frame-pixels)"
        in skip_reasons(report)["9201"]
    )
    assert report["options"]["max_frame_pixels"] == 110000


def test_truncated_webm_is_skipped_not_a_short_episode(converted_hostile_ssv2):
    _, out, report = converted_hostile_ssv2
    assert skip_reasons(report)["9200"].startswith("truncated video: the container declares 2.00 s")
    lengths = [json.loads(line)["length"] for line in (out / "meta" / "provenance.jsonl").read_text().splitlines()]
    assert lengths == [12, 12, 12, 12]


def test_one_malformed_ssv2_entry_skips_only_its_video(converted_hostile_ssv2):
    _, out, report = converted_hostile_ssv2
    reasons = skip_reasons(report)
    assert "'template' is a list, not text" in reasons["9202"]
    assert "'placeholders' is not a list of text" in reasons["9203"]
    assert "'label' is a dict, not text" in reasons["9204"]
    assert "labels maps 'Dropping something' to {'index': 3}, not a class index" in reasons["9205"]
    bad_entry = [item for item in reasons if item.startswith("something-something-v2-train.json#")]
    assert len(bad_entry) == 1 and "no string or integer 'id'" in reasons[bad_entry[0]]
    assert all(
        entry["path"].endswith("something-something-v2-train.json")
        for entry in report["skipped"]
        if entry["item"] in ("9202", "9205")
    )
    assert not list(out.rglob("*.tmp"))


@pytest.mark.parametrize(
    "file, content, message",
    [
        ("labels", b'["Pushing something from left to right"]', "must hold an object, found list"),
        ("train", b"null", "must hold a list, found null"),
        ("train", b'{"id": "1"}', "must hold a list, found dict"),
        ("validation", b"\xff\xfe[]", "not valid JSON"),
    ],
)
def test_unusable_ssv2_annotation_file_is_a_one_line_error(tmp_path, capsys, file, content, message):
    root = make_ssv2_sample(tmp_path / "root", num_videos=2, num_frames=4)
    (root / ANNOTATIONS.format(file)).write_bytes(content)
    code = main(["convert", "ssv2", str(root), str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert f"something-something-v2-{file}.json" in err and message in err
    assert not (tmp_path / "out").exists()


def test_non_utf8_test_answers_is_a_one_line_error(tmp_path, capsys):
    root = make_ssv2_sample(tmp_path / "root", num_videos=6, num_frames=4, layout="qualcomm")
    (root / "labels" / "test-answers.csv").write_bytes(b"5;Pushing something from left to right\n6;Caf\xe9\n")
    code = main(["convert", "ssv2", str(root), str(tmp_path / "out"), "--split", "test", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "test-answers.csv" in err and "UTF-8" in err


def costar_frame_file(path: Path, jpegs: list[bytes]) -> None:
    """Rewrite the `image` dataset of a CoStar file with these JPEG bytes (other keys kept)."""
    with h5py.File(path, "r+") as data:
        del data["image"]
        data["image"] = np.asarray(jpegs, dtype=bytes)


def test_costar_jpeg_declaring_a_huge_size_is_skipped_before_decoding(tmp_path, capsys):
    root = make_costar_sample(
        tmp_path / "costar", num_success=2, num_task_failure=0, num_error_failure=0, num_frames=3, image_size=(120, 160)
    )
    first, second = sorted((root / "blocks_only").glob("*.success.h5f"))
    with h5py.File(first, "r") as data:
        jpegs = [bytes(raw) for raw in data["image"][()]]
    costar_frame_file(first, [jpeg_declaring_size(jpegs[0], 20000, 20000), *jpegs[1:]])
    code = main(["convert", "costar", str(root), str(tmp_path / "out"), "--image-format", "png", "--no-progress"])
    report = read_report(tmp_path / "out")
    assert code == 0 and report["episodes_written"] == 1
    (skipped,) = report["skipped"]
    assert skipped["path"].endswith(first.name)
    assert (
        f"frame 0 cannot be decoded: declared frame size is above the limit of {4096 * 4096} pixels"
        in skipped["reason"]
    )


def test_costar_jpeg_size_limit_is_an_option(tmp_path):
    root = make_costar_sample(
        tmp_path / "costar", num_success=1, num_task_failure=0, num_error_failure=0, num_frames=2, image_size=(120, 160)
    )
    assert (
        main(["convert", "costar", str(root), str(tmp_path / "out"), "--max-frame-pixels", "10000", "--no-progress"])
        == 1
    )
    (skipped,) = read_report(tmp_path / "out")["skipped"]
    assert "declared frame size 160x120 is above the limit of 10000 pixels (--max-frame-pixels)" in skipped["reason"]


def test_costar_truncated_jpeg_is_skipped_not_a_grey_frame(tmp_path):
    root = make_costar_sample(
        tmp_path / "costar", num_success=2, num_task_failure=0, num_error_failure=0, num_frames=3, image_size=(120, 160)
    )
    first = sorted((root / "blocks_only").glob("*.success.h5f"))[0]
    with h5py.File(first, "r") as data:
        jpegs = [bytes(raw) for raw in data["image"][()]]
    costar_frame_file(first, [jpegs[0], jpegs[1][: len(jpegs[1]) // 2], jpegs[2]])
    assert main(["convert", "costar", str(root), str(tmp_path / "out"), "--image-format", "png", "--no-progress"]) == 0
    (skipped,) = read_report(tmp_path / "out")["skipped"]
    assert "frame 1 cannot be decoded: corrupt or truncated image" in skipped["reason"]


def test_costar_episode_memory_limit_is_an_option(tmp_path):
    root = make_costar_sample(
        tmp_path / "costar", num_success=1, num_task_failure=0, num_error_failure=0, num_frames=3, image_size=(480, 640)
    )
    assert main(["convert", "costar", str(root), str(tmp_path / "out"), "--max-episode-mb", "1", "--no-progress"]) == 1
    (skipped,) = read_report(tmp_path / "out")["skipped"]
    assert "3 frames of 640x480 need 3 MiB decoded besides" in skipped["reason"]
    assert "MiB of source data, above the limit of 1 MiB (--max-episode-mb)" in skipped["reason"]


def test_costar_non_utf8_split_list_names_the_list(tmp_path, capsys):
    root = make_costar_sample(tmp_path / "costar", num_success=2, num_task_failure=0, num_error_failure=0, num_frames=2)
    listing = next((root / "blocks_only").glob("*_train_files.txt"))
    listing.write_bytes(b"~/.keras/datasets/\xff\xfe.h5f\n")
    code = main(["convert", "costar", str(root), str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and listing.name in err and "UTF-8" in err
    assert not (tmp_path / "out").exists()


def test_berkeley_episode_memory_limit_is_an_option(tmp_path):
    from dataset_builders.samples import make_berkeley_sample

    root = make_berkeley_sample(tmp_path / "val", variant="raw", num_files=1, num_steps=4)
    assert (
        main(["convert", "berkeley", str(root), str(tmp_path / "out"), "--max-episode-mb", "1", "--no-progress"]) == 1
    )
    (skipped,) = read_report(tmp_path / "out")["skipped"]
    assert "(trajectory 0)" in skipped["path"] and "3 frames of 640x480 need 3 MiB decoded" in skipped["reason"]
