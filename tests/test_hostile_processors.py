"""Issue 44 (1): a saved processor pipeline may name registered processor steps only; nothing runs from its JSON."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hostile_inputs import hostile_step_entries
from lerobot.processor import PolicyProcessorPipeline
from test_eval_policies import save_probe

from affordhub.evaluation.policies import PolicyLoadError, PretrainedPolicy, parse_policy_spec
from affordhub.policies.affordance.processor_affordance import load_affordance_pre_post_processors
from affordhub.policies.processor_steps import UnknownProcessorStepError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    return save_probe(tmp_path_factory.mktemp("policy") / "probe")


def with_step(probe: Path, folder: Path, step: dict, filename: str = "policy_preprocessor.json") -> Path:
    """A copy of the probe policy whose saved pipeline `filename` starts with the hostile `step`."""
    folder.mkdir()
    for path in probe.iterdir():
        (folder / path.name).write_bytes(path.read_bytes())
    saved = json.loads((folder / filename).read_text())
    saved["steps"].insert(0, step)
    (folder / filename).write_text(json.dumps(saved))
    return folder


@pytest.mark.parametrize("name", sorted(hostile_step_entries(Path("/nonexistent")).keys()))
def test_lerobot_loading_refuses_every_unregistered_step(probe, tmp_path, name):
    marker = tmp_path / "ran"
    folder = with_step(probe, tmp_path / "policy", hostile_step_entries(marker)[name])
    with pytest.raises(UnknownProcessorStepError, match="refused|not a plain"):
        PolicyProcessorPipeline.from_pretrained(str(folder), config_filename="policy_preprocessor.json")
    with pytest.raises(UnknownProcessorStepError):
        load_affordance_pre_post_processors(str(folder))
    assert not marker.exists()


def test_eval_refuses_a_command_in_the_preprocessor_with_one_line(probe, tmp_path, capsys):
    from affordhub.cli import main

    marker = tmp_path / "ran"
    folder = with_step(probe, tmp_path / "policy", hostile_step_entries(marker)["popen"])
    code = main(
        ["eval", "--policy", str(folder), "--tasks", "push", "--episodes", "1", "--no-progress"]
        + ["--out", str(tmp_path / "eval")]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "'subprocess.Popen' is not a registered step" in err, err
    assert not marker.exists() and not (tmp_path / "eval" / "eval_info.json").exists()


def test_postprocessor_and_worker_loading_are_checked_too(probe, tmp_path):
    marker = tmp_path / "ran"
    folder = with_step(
        probe, tmp_path / "policy", hostile_step_entries(marker)["os_system"], "policy_postprocessor.json"
    )
    with pytest.raises(PolicyLoadError, match="policy_postprocessor.json: processor step class 'os.system'"):
        parse_policy_spec(str(folder))
    with pytest.raises(PolicyLoadError, match="os.system"):
        PretrainedPolicy(folder)
    assert not marker.exists()


def test_registered_steps_still_load_by_registry_name_or_class_path(probe, tmp_path):
    folder = tmp_path / "policy"
    folder.mkdir()
    for path in probe.iterdir():
        (folder / path.name).write_bytes(path.read_bytes())
    saved = json.loads((folder / "policy_preprocessor.json").read_text())
    from lerobot.processor.pipeline import ProcessorStepRegistry

    step = saved["steps"][0]
    step_class = ProcessorStepRegistry.get(step.pop("registry_name"))
    step["class"] = f"{step_class.__module__}.{step_class.__qualname__}"
    (folder / "policy_preprocessor.json").write_text(json.dumps(saved))
    pipeline = PolicyProcessorPipeline.from_pretrained(
        str(folder), config_filename="policy_preprocessor.json", overrides={"device_processor": {"device": "cpu"}}
    )
    assert type(pipeline.steps[0]) is step_class
    assert parse_policy_spec(str(folder)).kind == "pretrained"


@pytest.mark.slow
def test_lerobot_tools_get_the_guard_through_the_plugin(probe, tmp_path):
    """A fresh interpreter that only runs lerobot's plugin discovery (as `lerobot-eval` does) refuses the step."""
    marker = tmp_path / "ran"
    folder = with_step(probe, tmp_path / "policy", hostile_step_entries(marker)["popen"])
    script = (
        "from lerobot.utils.import_utils import register_third_party_plugins\n"
        "register_third_party_plugins()\n"
        "from lerobot.processor import PolicyProcessorPipeline\n"
        "try:\n"
        f"    PolicyProcessorPipeline.from_pretrained({str(folder)!r}, config_filename='policy_preprocessor.json')\n"
        "except ImportError as error:\n"
        "    print('refused:', type(error).__name__)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)
    assert "refused: UnknownProcessorStepError" in result.stdout, result.stderr[-2000:]
    assert not marker.exists()
