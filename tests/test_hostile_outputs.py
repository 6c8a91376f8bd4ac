"""Issue 44 (5): no command's OUT may be, contain or lie inside one of its inputs (links resolved), and
`--overwrite` never deletes through a symbolic link: a one-line error, the user's data untouched."""

from pathlib import Path

import pytest

from affordhub.cli import main
from affordhub.errors import AffordhubError
from affordhub.utils.files import prepare_output_dir
from dataset_builders.samples import make_berkeley_sample


def files_of(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def convert(src: Path, out: Path, *flags: str) -> int:
    return main(["convert", "berkeley", str(src), str(out), "--image-format", "png", "--no-progress", *flags])


def one_line_error(capsys, *fragments: str) -> None:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and all(f in err for f in fragments), err


@pytest.fixture
def raw(tmp_path):
    return make_berkeley_sample(tmp_path / "DS" / "raw", num_files=1, num_steps=3)


def test_convert_with_src_inside_out_and_overwrite_keeps_the_source(raw, tmp_path, capsys):
    ds = tmp_path / "DS"
    (ds / "meta").mkdir()
    (ds / "meta" / "info.json").write_text("{}")  # DS looks like an earlier conversion: --overwrite would delete it
    before = files_of(raw)
    assert convert(raw, ds, "--overwrite") == 2
    one_line_error(capsys, "overlap", str(raw))
    assert files_of(raw) == before


@pytest.mark.parametrize("where", ["inside_src", "src_itself", "through_a_link"])
def test_convert_refuses_out_overlapping_src(raw, tmp_path, capsys, where):
    if where == "through_a_link":
        (tmp_path / "alias").symlink_to(tmp_path / "DS")
        src, out = tmp_path / "alias" / "raw", tmp_path / "DS"
    else:
        src, out = raw, raw / "out" if where == "inside_src" else raw
    before = files_of(raw)
    assert convert(src, out) == 2
    one_line_error(capsys, "overlap")
    assert files_of(raw) == before and not (raw / "out").exists()


def test_merge_refuses_an_input_that_is_out(raw, tmp_path, capsys):
    dataset = tmp_path / "one"
    assert convert(raw, dataset) == 0
    capsys.readouterr()
    before = files_of(dataset)
    for out in (dataset, dataset / "merged"):
        assert main(["merge", str(out), str(dataset), "--overwrite"]) == 2
        one_line_error(capsys, "overlap", str(dataset))
    assert files_of(dataset) == before


def test_overwrite_through_a_symlinked_out_is_a_one_line_error(raw, tmp_path, capsys):
    real = tmp_path / "real"
    assert convert(raw, real) == 0
    (real / "unrelated.txt").write_text("the user's notes")
    (tmp_path / "link").symlink_to(real)
    capsys.readouterr()
    before = files_of(real)
    assert convert(raw, tmp_path / "link", "--overwrite") == 2
    one_line_error(capsys, "is a symbolic link to", "does not delete through links")
    assert files_of(real) == before and (tmp_path / "link").is_symlink()


def test_a_dangling_symlink_out_is_a_one_line_error(raw, tmp_path, capsys):
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    assert convert(raw, tmp_path / "link") == 2
    one_line_error(capsys, "symbolic link to nothing")


def test_every_command_with_an_out_uses_the_policy(tmp_path, monkeypatch):
    """train, eval, experiment, explore and study hand their inputs to the same check (here called as they call it)."""
    from affordhub.evaluation.runner import _policy_folder
    from affordhub.experiments.table2 import Table2Options, run_table2
    from affordhub.training.loop import _prepare_out_dir

    data = tmp_path / "data"
    data.mkdir()
    with pytest.raises(AffordhubError, match="overlap"):
        _prepare_out_dir(data / "run", resume=False, datasets=[str(data)])
    with pytest.raises(AffordhubError, match="overlap"):
        run_table2(data / "table", Table2Options(budget="toy", model=str(data), no_progress=True))
    assert not (data / "table").exists()
    with pytest.raises(AffordhubError, match="overlap"):
        prepare_output_dir(tmp_path, error=AffordhubError, inputs=[_policy_folder(str(data))])
    monkeypatch.chdir(tmp_path)  # a built-in policy reads no folder: OUT anywhere under the working folder is fine
    assert prepare_output_dir(tmp_path / "eval", error=AffordhubError, inputs=[_policy_folder("scripted")]) == "new"
    assert prepare_output_dir(tmp_path / "x", error=AffordhubError, inputs=["lerobot/some_hub_repo", ""]) == "new"
