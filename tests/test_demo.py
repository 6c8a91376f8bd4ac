"""`affordhub demo --quick`: the README's main job, end to end at toy sizes."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from affordhub.demo import QUICK, DemoError, run_demo


@pytest.fixture(scope="module")
def quick_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "out"
    stages = run_demo(out, quick=True, seed=0, workers=2)
    return out, stages


def test_quick_demo_produces_every_artefact(quick_demo):
    out, stages = quick_demo
    assert list(stages) == ["simdata", "convert", "vqvae", "prior", "goals", "eval"]
    assert stages["simdata"]["episodes"] == QUICK.sim_episodes
    assert all(entry["episodes"] > 0 for entry in stages["convert"]["datasets"].values())

    from affordhub.policies.affordance import AffordancePolicy

    policy = AffordancePolicy.from_pretrained(stages["prior"]["policy_dir"])
    assert policy.config.stage == "prior"
    assert (Path(stages["prior"]["policy_dir"]) / "README.md").exists()

    grid = np.asarray(Image.open(out / "goals.png"))
    scenes = len(stages["goals"]["scenes"])
    assert scenes >= 6  # at least 2 test goals for each of the 3 tasks
    cell = 64 * 3  # cells are enlarged 3x
    assert grid.shape[0] >= scenes * cell and grid.shape[1] >= (1 + QUICK.num_goals) * cell

    quality = json.loads((out / "metrics" / "metrics.json").read_text())
    assert quality["rows"]["affordance"]["goals"] == QUICK.metric_scenes * QUICK.num_goals
    assert quality["rows"]["copy the input"]["change_rate"] == 0.0
    card = (Path(stages["prior"]["policy_dir"]) / "README.md").read_text()
    assert "## Goal quality (held-out simulator scenes)" in card and "| copy the input |" in card

    results = (out / "results.md").read_text()
    assert "scripted" in results and "random" in results
    for policy_name in ("scripted", "random"):
        info = json.loads((out / "eval" / policy_name / "eval_info.json").read_text())
        assert len(info["per_episode"]) == scenes * QUICK.eval_episodes
    assert stages["eval"]["rows"]["scripted"]["videos"], "the scripted rollouts come with a video"


def test_existing_out_is_refused_and_resume_reuses_stages(quick_demo, capsys):
    out, stages = quick_demo
    with pytest.raises(DemoError, match="--resume"):
        run_demo(out, quick=True)
    again = run_demo(out, quick=True, resume=True)
    assert again == stages
    assert capsys.readouterr().out.count("done in an earlier run, reused") == 6


def test_cli_refuses_existing_out_with_exit_code_2(quick_demo):
    out, _ = quick_demo
    proc = subprocess.run(
        [sys.executable, "-m", "affordhub.cli", "demo", "--quick", "--out", str(out)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "--resume" in proc.stderr and "Traceback" not in proc.stderr
