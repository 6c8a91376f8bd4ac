"""`affordhub convert` / `affordhub merge`: exit codes, summaries, one-line errors, offline push."""

import json

import pytest
from hostile_inputs import write_hostile_npy
from test_builders_helpers import open_dataset

from affordhub.cli import main
from dataset_builders.samples import make_berkeley_sample, make_costar_sample


@pytest.fixture(scope="module")
def val_root(tmp_path_factory):
    root = make_berkeley_sample(
        tmp_path_factory.mktemp("val") / "small", variant="small", num_files=2, num_steps=3, broken=True
    )
    write_hostile_npy(root / "broken" / "hostile.npy", root / "PWNED")
    return root


def test_convert_summary_and_exit_code(val_root, tmp_path, capsys):
    code = main(
        [
            "convert",
            "berkeley",
            str(val_root),
            str(tmp_path / "out"),
            "--size",
            "32",
            "--no-progress",
            "--repo-id",
            "me/val",
        ]
    )
    captured = capsys.readouterr()
    assert code == 0
    assert "berkeley: 2 episodes, 4 frames at 5 fps from 5 work items" in captured.out
    assert "hostile.npy: refusing" in captured.out and "skipped 3" in captured.out
    assert open_dataset(tmp_path / "out").repo_id == "local/out"  # the folder is opened under any label
    assert json.loads((tmp_path / "out" / "meta" / "conversion_report.json").read_text())["repo_id"] == "me/val"


def test_existing_out_is_a_one_line_error(val_root, tmp_path, capsys):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("mine")
    code = main(["convert", "berkeley", str(val_root), str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert (
        code == 2
        and err.startswith("affordhub convert berkeley: error: ")
        and "--resume" in err
        and "Traceback" not in err
    )
    assert err.count("\n") == 1 and (tmp_path / "out" / "keep.txt").read_text() == "mine"


def test_nothing_usable_exits_nonzero(tmp_path, capsys):
    root = make_costar_sample(tmp_path / "costar", num_success=0, num_task_failure=0, num_error_failure=2)
    code = main(["convert", "costar", str(root), str(tmp_path / "out"), "--outcome", "all", "--no-progress"])
    captured = capsys.readouterr()
    assert code == 1 and "0 frames" in captured.out and "no episode could be converted" in captured.err


def test_bad_arguments_exit_2(val_root, tmp_path, capsys):
    assert (
        main(["convert", "berkeley", str(val_root), str(tmp_path / "o"), "--num-shards", "2", "--shard-index", "5"])
        == 2
    )
    assert "--shard-index" in capsys.readouterr().err
    with pytest.raises(SystemExit) as error:
        main(["convert", "costar", str(val_root), str(tmp_path / "o"), "--outcome", "maybe"])
    assert error.value.code == 2


def test_push_to_hub_offline_fails_clearly(val_root, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    code = main(
        [
            "convert",
            "berkeley",
            str(val_root),
            str(tmp_path / "out"),
            "--size",
            "32",
            "--no-progress",
            "--push-to-hub",
            "--repo-id",
            "someone/val-affordances",
        ]
    )
    err = capsys.readouterr().err
    assert code == 1 and "offline" in err.lower() and "Traceback" not in err, err
    assert open_dataset(tmp_path / "out").num_episodes == 2  # the local dataset is complete regardless


def test_shards_and_merge_cli(val_root, tmp_path, capsys):
    for index in range(2):
        assert main(
            [
                "convert",
                "berkeley",
                str(val_root),
                str(tmp_path / f"s{index}"),
                "--size",
                "32",
                "--image-format",
                "png",
                "--no-progress",
                "--num-shards",
                "2",
                "--shard-index",
                str(index),
            ]
        ) in (0, 1)
    shards = [str(tmp_path / f"s{i}") for i in range(2)]
    assert not (tmp_path / "s0" / "meta" / "info.json").exists()  # shard 0 holds only the broken files
    assert main(["merge", str(tmp_path / "merged"), *shards]) == 0
    out = capsys.readouterr().out
    assert "berkeley: 2 episodes, 4 frames at 5 fps from 5 work items" in out and "skipped 3" in out
    provenance = [
        json.loads(line) for line in (tmp_path / "merged" / "meta" / "provenance.jsonl").read_text().splitlines()
    ]
    assert [p["episode_index"] for p in provenance] == [0, 1]
    assert main(["merge", str(tmp_path / "merged"), *shards]) == 2
