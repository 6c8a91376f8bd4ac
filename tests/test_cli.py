"""The console script exists and lists every subcommand."""

import subprocess
import sys


def test_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "affordhub.cli", "--help"], capture_output=True, text=True, check=True)
    for name in ["convert", "train", "sample", "simdata", "eval", "demo", "metrics", "study", "app"]:
        assert name in out.stdout


def test_every_error_class_derives_from_affordhub_error():
    import pickle

    from affordhub.demo import DemoError
    from affordhub.errors import AffordhubError
    from affordhub.evaluation import EvalError, PolicyLoadError
    from affordhub.goals import GoalSamplerError
    from affordhub.metrics.goal_quality import SceneReadbackError
    from affordhub.policies.affordance.checkpoint import CheckpointError
    from affordhub.sim.rendering import RenderingUnavailableError
    from affordhub.sim.simdata import UnstableEpisodeError
    from affordhub.training import TrainingError
    from dataset_builders.base import SourceError
    from dataset_builders.conversion import ConversionError
    from dataset_builders.hub import HubPushError
    from dataset_builders.safe_pickle import UnsafePickleError

    for cls in (
        DemoError,
        EvalError,
        PolicyLoadError,
        CheckpointError,
        RenderingUnavailableError,
        UnstableEpisodeError,
        TrainingError,
        SourceError,
        HubPushError,
        UnsafePickleError,
        ConversionError,
        GoalSamplerError,
        SceneReadbackError,
    ):
        assert issubclass(cls, AffordhubError), cls
    # the builtin bases callers already catch are kept
    assert issubclass(EvalError, ValueError) and issubclass(UnsafePickleError, pickle.UnpicklingError)


def _run_cli_raising(monkeypatch, error: BaseException):
    import affordhub.commands.demo as demo_command
    from affordhub.cli import main

    def run(args):
        raise error

    monkeypatch.setattr(demo_command, "run", run)
    return main(["demo", "--out", "nowhere"])


def test_an_affordhub_error_is_one_line_and_exit_2(monkeypatch, capsys):
    from affordhub.errors import AffordhubError

    assert _run_cli_raising(monkeypatch, AffordhubError("the folder is in the way\nsecond line")) == 2
    assert capsys.readouterr().err == "affordhub demo: error: the folder is in the way\nsecond line\n"


def test_an_unexpected_exception_keeps_its_traceback(monkeypatch):
    import pytest

    with pytest.raises(ZeroDivisionError):
        _run_cli_raising(monkeypatch, ZeroDivisionError("a bug"))


def test_a_failing_command_prints_traceback_free_one_liner_in_a_process(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "mine.txt").write_text("keep")
    proc = subprocess.run(
        [sys.executable, "-m", "affordhub.cli", "eval-table", str(tmp_path / "out")], capture_output=True, text=True
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("affordhub eval-table: error: ") and proc.stderr.count("\n") == 1
