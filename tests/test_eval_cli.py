"""`affordhub eval` / `eval-table` end to end on the real MuJoCo Panda tasks (small runs)."""

from __future__ import annotations

import json

import pytest

from affordhub.cli import main
from affordhub.evaluation import evaluate


@pytest.fixture(scope="module")
def scripted_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "scripted"
    code = main(
        [
            "eval",
            "--policy",
            "scripted",
            "--tasks",
            "push,stack",
            "--episodes",
            "1",
            "--videos",
            "1",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    return code, out


def test_eval_cli_writes_results_and_videos(scripted_run, capsys):
    code, out = scripted_run
    assert code == 0
    info = json.loads((out / "eval_info.json").read_text())
    assert info["policy"] == "scripted" and info["config"]["test_goals"] == {"push": 2, "stack": 2}
    assert info["overall"]["n_episodes"] == 4 and info["overall"]["pc_success"] == 100.0
    assert [p.name for p in sorted((out / "videos").glob("*.mp4"))] == [
        "push_goal0_trial00.mp4",
        "stack_goal0_trial00.mp4",
    ]
    assert "| scripted | 100% [" in (out / "results.md").read_text()


def test_eval_cli_refuses_to_overwrite_and_reports_bad_input(scripted_run, tmp_path, capsys):
    _, out = scripted_run
    capsys.readouterr()
    assert main(["eval", "--policy", "scripted", "--tasks", "push", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["eval", "--policy", "scripted", "--tasks", "push,fly", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "unknown task(s) fly; valid tasks: push, pick_place, stack" in err and len(err.splitlines()) == 1
    assert main(["eval", "--policy", str(tmp_path / "nope"), "--tasks", "push", "--out", str(tmp_path / "b")]) == 2
    assert "not a local directory" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_eval_table_merges_runs(scripted_run, tmp_path, capsys):
    _, out = scripted_run
    random = tmp_path / "random"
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
                "--videos",
                "0",
                "--no-progress",
                "--out",
                str(random),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert main(["eval-table", str(out), str(random)]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0] == "| Policy | Pushing | Stacking | Overall |"
    assert table[2].startswith("| scripted | 100% [") and table[3].startswith("| random | 0% [0, 66] (0/2) | – |")
    (tmp_path / "bad.json").write_text("{}")
    assert main(["eval-table", str(tmp_path / "bad.json")]) == 2


def test_real_env_results_do_not_depend_on_workers(tmp_path):
    kw = {"episodes": 1, "seed": 7, "videos": 0, "progress": False}
    one = evaluate("random", ["pick_place"], workers=1, out=tmp_path / "one", **kw)
    two = evaluate("random", ["pick_place"], workers=2, out=tmp_path / "two", **kw)
    assert [vars(e) for e in one.episodes] == [vars(e) for e in two.episodes]
    assert not any(e.failed_to_run for e in one.episodes)


@pytest.mark.slow
def test_paper_protocol_scripted_near_perfect_random_near_zero(tmp_path):
    """Table II's protocol (2 test goals x 10 trials per task) through the CLI path with 2 workers."""
    kw = {"episodes": 10, "seed": 0, "workers": 2, "videos": 0, "progress": False}
    scripted = evaluate("scripted", ["push", "pick_place", "stack"], out=tmp_path / "scripted", **kw)
    random = evaluate("random", ["push", "pick_place", "stack"], out=tmp_path / "random", **kw)
    for task in ("push", "pick_place", "stack"):
        assert scripted.per_task[task].n_episodes == 20
        assert scripted.per_task[task].pc_success >= 90.0, task
        assert random.per_task[task].pc_success <= 10.0, task
    assert not scripted.problem_episodes and not random.problem_episodes
