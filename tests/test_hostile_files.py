"""Issue 44 (3): a source item may only be a regular file inside SRC after resolving links, for every source.

A link to a file outside SRC, a FIFO (which would block the reader forever), a device, a folder named like a
source file or a dangling link is a named skip; an index file (split list, annotation) that is one of those is
a one-line error; the provenance only ever names files inside SRC.
"""

import json
import os
import shutil
import signal
from pathlib import Path

import pytest
from hostile_inputs import plant_non_regular_items

from affordhub.cli import main
from dataset_builders.base import SourceError, regular_file_in
from dataset_builders.samples import make_berkeley_sample, make_costar_sample, make_ssv2_sample


@pytest.fixture(autouse=True)
def no_hang():
    """A reader that blocks on a FIFO fails the test instead of hanging the suite."""

    def hung(signum, frame):
        raise TimeoutError("the conversion blocked (a FIFO was opened?)")

    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(240)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


def _ssv2(root: Path) -> tuple[Path, Path, str]:
    make_ssv2_sample(root, num_videos=3, num_frames=4)
    return root, root / "20bn-something-something-v2", ".webm"


SOURCES = {
    "berkeley": lambda root: (make_berkeley_sample(root, num_files=2, num_steps=3), root, ".npy"),
    "costar": lambda root: (
        make_costar_sample(
            root, num_success=2, num_task_failure=0, num_error_failure=0, num_frames=2, image_size=(60, 80)
        ),
        root / "blocks_only",
        ".success.h5f",
    ),
    "ssv2": _ssv2,
}


@pytest.mark.parametrize("source", sorted(SOURCES))
def test_non_regular_or_outside_items_are_named_skips(tmp_path, source):
    root, folder, suffix = SOURCES[source](tmp_path / "src")
    good = sorted(folder.rglob(f"*{suffix}"))
    outside = tmp_path / "outside"
    outside.mkdir()
    shutil.copyfile(good[0], outside / f"secret{suffix}")
    planted = plant_non_regular_items(folder, suffix, outside / f"secret{suffix}")
    if source == "ssv2":  # SSv2 items are annotated ids: annotate the planted ones as train videos
        path = root / "annotations" / "something-something-v2-train.json"
        entries = json.loads(path.read_text())
        template = entries[0]
        path.write_text(json.dumps(entries + [{**template, "id": p.name[: -len(suffix)]} for p in planted.values()]))
    out = tmp_path / "out"
    code = main(["convert", source, str(root), str(out), "--image-format", "png", "--no-progress"])
    report = json.loads((out / "meta" / "conversion_report.json").read_text())
    reasons = {Path(entry["path"]).name: entry["reason"] for entry in report["skipped"]}
    assert code == 0 and report["items_total"] >= len(planted) + 2
    expected = {
        "outside_link": "is a link to a file outside SRC: refused",
        "fifo": "is a FIFO, not a regular file: refused",
        "device_link": "is a link to a file outside SRC: refused",
        "folder": "is a folder, not a regular file: refused",
        "dangling_link": "missing (or a link to nothing)",
    }
    for kind, path in planted.items():
        assert expected[kind] in reasons[path.name], (kind, reasons)
    provenance = (out / "meta" / "provenance.jsonl").read_text()
    assert "secret" not in provenance and "outside" not in provenance
    assert not list(out.rglob("*secret*"))


def test_a_link_inside_src_is_followed(tmp_path):
    root = make_berkeley_sample(tmp_path / "src", num_files=1, num_steps=3)
    (good,) = root.rglob("*.npy")
    (root / "again.npy").symlink_to(good)
    assert regular_file_in(root, root / "again.npy") == good.resolve()
    assert (
        main(["convert", "berkeley", str(root), str(tmp_path / "out"), "--no-progress", "--image-format", "png"]) == 0
    )
    assert json.loads((tmp_path / "out" / "meta" / "conversion_report.json").read_text())["episodes_written"] == 2


def test_src_given_through_a_link_is_still_inside(tmp_path):
    root = make_berkeley_sample(tmp_path / "src", num_files=1, num_steps=3)
    (tmp_path / "alias").symlink_to(root)
    (good,) = root.rglob("*.npy")
    alias_item = tmp_path / "alias" / good.relative_to(root)
    assert regular_file_in(tmp_path / "alias", alias_item) == good.resolve()
    with pytest.raises(SourceError, match="outside SRC"):
        regular_file_in(tmp_path / "elsewhere", alias_item)


@pytest.mark.parametrize(
    "source, index",
    [
        ("costar", "blocks_only/costar_block_stacking_dataset_v0.4_blocks_only_success_only_train_files.txt"),
        ("ssv2", "annotations/something-something-v2-validation.json"),
        ("ssv2", "annotations/something-something-v2-train.json"),
    ],
)
def test_an_index_file_that_is_a_fifo_is_a_one_line_error(tmp_path, capsys, source, index):
    root, _, _ = SOURCES[source](tmp_path / "src")
    (root / index).unlink()
    os.mkfifo(root / index)
    code = main(["convert", source, str(root), str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "is a FIFO, not a regular file" in err and Path(index).name in err
    assert not (tmp_path / "out").exists()


def test_sockets_and_devices_inside_src_are_refused(tmp_path):
    import socket
    import stat

    server = socket.socket(socket.AF_UNIX)
    server.bind(str(tmp_path / "listening.npy"))
    try:
        with pytest.raises(SourceError, match="is a socket, not a regular file"):
            regular_file_in(tmp_path, tmp_path / "listening.npy")
    finally:
        server.close()
    try:
        os.mknod(tmp_path / "zero.npy", stat.S_IFCHR | 0o600, os.makedev(1, 5))
    except (PermissionError, OSError):
        pytest.skip("creating a device node needs privileges")
    with pytest.raises(SourceError, match="is a character device, not a regular file"):
        regular_file_in(tmp_path, tmp_path / "zero.npy")
