"""Careless command lines are one-line errors with exit 2 and leave OUT as it was."""

import json
import os
from pathlib import Path

import pytest

from affordhub.cli import main
from dataset_builders.samples import make_berkeley_sample, make_costar_sample

CONVERT = ["--size", "32", "--image-format", "png", "--no-progress"]


@pytest.fixture(scope="module")
def val_root(tmp_path_factory):
    return make_berkeley_sample(tmp_path_factory.mktemp("val") / "small", variant="small", num_files=2, num_steps=3)


@pytest.fixture(scope="module")
def finished_out(val_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "val"
    assert main(["convert", "berkeley", str(val_root), str(out), *CONVERT]) == 0
    return out


def snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in sorted(folder.rglob("*"))}


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize(
    "argv, changed",
    [
        (["convert", "costar", "{costar}", "{out}", *CONVERT], "source, source_options, src"),
        (["convert", "berkeley", "{val}", "{out}", "--size", "48", "--image-format", "png", "--no-progress"], "size"),
        (["convert", "berkeley", "{val}", "{out}", "--size", "32", "--no-progress"], "image_format"),
        (["convert", "berkeley", "{val}", "{out}", *CONVERT, "--val-inverted"], "source_options"),
    ],
)
def test_resume_into_a_finished_out_with_other_source_or_options_is_refused(
    finished_out, val_root, tmp_path, capsys, argv, changed
):
    costar = make_costar_sample(
        tmp_path / "costar", num_success=1, num_task_failure=0, num_error_failure=0, num_frames=2
    )
    before = snapshot(finished_out)
    argv = [a.format(costar=costar, out=finished_out, val=val_root) for a in argv]
    assert main([*argv, "--resume"]) == 2
    assert f"cannot resume: the finished conversion in {finished_out} used different {changed}" in one_line_error(
        capsys
    )
    assert snapshot(finished_out) == before


def test_resume_into_a_finished_out_with_the_same_options_reports_it(finished_out, val_root, capsys):
    assert main(["convert", "berkeley", str(val_root), str(finished_out), *CONVERT, "--resume"]) == 0
    assert "berkeley: 2 episodes" in capsys.readouterr().out


def unwritable_folder(tmp_path: Path) -> Path:
    """A folder this process cannot create anything in (root ignores permission bits: use /sys then)."""
    if os.geteuid() == 0:
        if not Path("/sys").is_dir():
            pytest.skip("no unwritable folder available to root")
        return Path("/sys")
    folder = tmp_path / "read_only"
    folder.mkdir()
    folder.chmod(0o500)
    return folder


@pytest.mark.parametrize("case", ["file", "under_file", "unwritable"])
def test_out_that_cannot_be_a_folder_is_a_one_line_error(val_root, tmp_path, capsys, case):
    (tmp_path / "a_file").write_text("mine")
    out = {
        "file": tmp_path / "a_file",
        "under_file": tmp_path / "a_file" / "out",
        "unwritable": unwritable_folder(tmp_path) / "affordhub_out",
    }[case]
    assert main(["convert", "berkeley", str(val_root), str(out), *CONVERT]) == 2
    assert str(out) in one_line_error(capsys)
    assert (tmp_path / "a_file").read_text() == "mine" and not out.is_dir()


def test_merge_into_a_file_is_a_one_line_error(finished_out, tmp_path, capsys):
    (tmp_path / "a_file").write_text("mine")
    assert main(["merge", str(tmp_path / "a_file"), str(finished_out)]) == 2
    assert "a_file is a file, not a folder" in one_line_error(capsys)


def test_eval_out_a_file_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "a_file").write_text("mine")
    assert (
        main(
            [
                "eval",
                "--policy",
                "random",
                "--tasks",
                "push",
                "--episodes",
                "1",
                "--no-progress",
                "--out",
                str(tmp_path / "a_file"),
            ]
        )
        == 2
    )
    assert "a_file is a file, not a folder" in one_line_error(capsys)
    assert (tmp_path / "a_file").read_text() == "mine"


@pytest.mark.parametrize(
    "command, option, message",
    [
        ("convert", ["--size", "100000"], "argument --size: must be in [8, 1024], got 100000"),
        ("convert", ["--workers", "100000"], "argument --workers: must be in [1, 1000]"),
        ("convert", ["--max-frame-pixels", "0"], "argument --max-frame-pixels: must be in [1, "),
        ("convert", ["--max-episode-mb", "10000000"], "argument --max-episode-mb: must be in [1, 65536]"),
        ("convert", ["--items-per-part", "0"], "argument --items-per-part: must be in [1, "),
        ("convert", ["--num-shards", "1000000000"], "argument --num-shards: must be in [1, 10000]"),
        ("convert", ["--shard-index", "-1"], "argument --shard-index: must be in [0, 9999]"),
        ("convert", ["--executor", "local", "--tasks", "100000"], "argument --tasks: must be in [1, 1000]"),
        ("convert", ["--cpus-per-task", "0"], "argument --cpus-per-task: must be in [1, 256]"),
        ("convert", ["--limit", "0"], "argument --limit: must be in [1, "),
        ("convert", ["--fps", "nan"], "argument --fps: must be a finite number, got nan"),
        ("convert", ["--fps", "inf"], "argument --fps: must be a finite number, got inf"),
        ("convert", ["--fps", "0"], "argument --fps: must be in [0.01, 1000.0], got 0.0"),
        ("convert", ["--size", "1e3"], "argument --size: expected an integer, got '1e3'"),
        ("simdata", ["--episodes", "1000000000"], "argument --episodes: must be in [1, 1000000]"),
        ("simdata", ["--episodes", "1", "--fps=-inf"], "argument --fps: must be a finite number, got -inf"),
    ],
)
def test_unbounded_knobs_are_refused_while_parsing(val_root, tmp_path, capsys, command, option, message):
    argv = ["convert", "berkeley", str(val_root)] if command == "convert" else ["simdata"]
    with pytest.raises(SystemExit) as exit_:
        main([*argv, str(tmp_path / "out"), "--no-progress", *option])
    assert exit_.value.code == 2 and message in one_line_error(capsys)
    assert not (tmp_path / "out").exists()


def test_bounds_hold_for_options_built_in_code(val_root):
    from affordhub.utils.options import OptionError
    from dataset_builders.conversion import ConversionError, ConvertOptions
    from dataset_builders.distributed import ExecutorOptions
    from dataset_builders.sim import SimOptions, SimSource

    with pytest.raises(OptionError, match=r"--episodes must be in \[1, 1000000\], got 1000000000"):
        SimSource(SimSource.default_src(), SimOptions(episodes=10**9))
    for bad in ({"fps": float("nan")}, {"num_shards": 10**9}, {"size": 10**5}, {"workers": 0}):
        with pytest.raises(ConversionError, match="must be"):
            ConvertOptions(**bad).validate()
    with pytest.raises(ConversionError, match=r"--tasks must be in \[1, 1000\]"):
        ExecutorOptions(tasks=100_000).validate()


def test_a_finished_report_records_what_resume_must_match(finished_out):
    fingerprint = json.loads((finished_out / "meta" / "conversion_report.json").read_text())["fingerprint"]
    assert fingerprint["source"] == "berkeley" and fingerprint["size"] == 32 and fingerprint["image_format"] == "png"


def test_more_ranks_than_work_items_is_a_one_line_error(val_root, tmp_path, capsys):
    argv = ["convert", "berkeley", str(val_root), str(tmp_path / "out"), "--no-progress", "--executor", "local"]
    assert main([*argv, "--tasks", "3"]) == 2  # the sample has 2 files: a third rank would convert nothing
    assert "--tasks 3 is more than the 2 work items: pass --tasks 2 or fewer" in one_line_error(capsys)
    assert not (tmp_path / "out").exists()
