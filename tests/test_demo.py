"""`affordhub demo --quick`: the README's main job, end to end at toy sizes."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from affordhub.demo import AFFORDANCE_ROW, FULL, QUICK, DemoError, run_demo


@pytest.fixture(scope="module")
def quick_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "out"
    stages = run_demo(out, quick=True, seed=0, workers=2)
    return out, stages


def test_quick_demo_produces_every_artefact(quick_demo):
    out, stages = quick_demo
    assert list(stages) == ["simdata", "convert", "vqvae", "prior", "goals", "explore", "eval"]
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
    assert policy.config.matching_preset() == "demo" and "# Affordance model (demo preset)" in card

    # The exploration stage: goals from the demo's own prior, a trained action head, a normal policy folder.
    explored = AffordancePolicy.from_pretrained(stages["explore"]["policy_dir"])
    assert explored.config.stage == "action" and explored.config.action_mode == "position"
    metadata = json.loads((Path(stages["explore"]["policy_dir"]) / "training_metadata.json").read_text())
    assert metadata["exploration"]["method"] == "ours"
    assert metadata["exploration"]["episodes"] == QUICK.explore_episodes
    assert Path(metadata["exploration"]["encoder"]) == Path(stages["prior"]["policy_dir"])
    from affordhub.exploration.learner import reset_parameters, use_action_head
    from affordhub.exploration.loop import hash_seed

    assert explored.config.action_head_type == "spatial"  # the demo explores with the default learner
    use_action_head(policy, "spatial")
    reset_parameters(policy.action_head, hash_seed(0, 7))  # the untrained head exploration started from (seed 0)
    untrained, trained = policy.action_head.state_dict(), explored.action_head.state_dict()
    assert any(not torch.equal(trained[k], untrained[k]) for k in trained), "BC updates changed the head"
    rounds = (Path(stages["explore"]["run"]) / "metrics.jsonl").read_text().splitlines()
    assert len(rounds) == QUICK.explore_episodes // QUICK.explore_episodes_per_round
    episodes = sorted((Path(stages["explore"]["run"]) / "episodes").glob("episode_*.npz"))
    assert len(episodes) == QUICK.explore_episodes == stages["explore"]["dataset_episodes"]
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/explore", root=stages["explore"]["dataset"])
    assert dataset.meta.total_episodes == QUICK.explore_episodes
    assert dataset.meta.total_frames == QUICK.explore_episodes * (QUICK.explore_episode_steps + 1)

    results = (out / "results.md").read_text()
    for row in (AFFORDANCE_ROW, "scripted", "random"):
        assert f"| {row} |" in results
    for policy_name in ("affordance", "scripted", "random"):
        info = json.loads((out / "eval" / policy_name / "eval_info.json").read_text())
        assert len(info["per_episode"]) == scenes * QUICK.eval_episodes
    affordance_info = json.loads((out / "eval" / "affordance" / "eval_info.json").read_text())
    assert affordance_info["config"]["action_mode"] == "position"
    overall = f"{stages['eval']['rows']['affordance']['pc_success']['overall']:.0f}%"
    explored_card = (Path(stages["explore"]["policy_dir"]) / "README.md").read_text()
    assert f"**Table II row** (success on the test goals, {QUICK.eval_episodes} trials per goal)" in explored_card
    assert f"overall {overall}." in explored_card and "ours (affordance model) goals from" in explored_card
    assert "# Affordance model (demo preset)" in explored_card
    assert set(stages["eval"]["rows"]) == {"affordance", "scripted", "random"}
    assert stages["eval"]["rows"]["scripted"]["videos"], "the scripted rollouts come with a video"


def test_demo_explores_like_one_method_of_the_small_table2_budget():
    from affordhub.experiments.table2 import BUDGETS

    small = BUDGETS["small"]
    assert (FULL.explore_episodes, FULL.explore_episode_steps) == (small.explore_episodes, small.episode_steps)
    assert (FULL.explore_episodes_per_round, FULL.explore_updates_per_round) == (
        small.episodes_per_round,
        small.updates_per_round,
    )


def test_existing_out_is_refused_and_resume_reuses_stages(quick_demo, capsys):
    out, stages = quick_demo
    with pytest.raises(DemoError, match="--resume"):
        run_demo(out, quick=True)
    again = run_demo(out, quick=True, resume=True)
    assert again == stages
    assert capsys.readouterr().out.count("done in an earlier run, reused") == 7


def test_resume_of_a_demo_from_before_the_exploration_stage_explores_and_evaluates_again(quick_demo, tmp_path):
    out, stages = quick_demo
    old = tmp_path / "out"
    shutil.copytree(out, old)
    state = json.loads((old / "demo_state.json").read_text())
    del state["stages"]["explore"], state["stages"]["eval"]["rows"]["affordance"]
    (old / "demo_state.json").write_text(json.dumps(state))
    shutil.rmtree(old / "runs" / "explore")

    again = run_demo(old, quick=True, resume=True)
    assert Path(again["explore"]["policy_dir"]) == old / "runs" / "explore" / "policy"
    assert set(again["eval"]["rows"]) == {"affordance", "scripted", "random"}
    assert again["eval"]["rows"]["affordance"]["pc_success"] == stages["eval"]["rows"]["affordance"]["pc_success"]
    assert f"| {AFFORDANCE_ROW} |" in (old / "results.md").read_text()


def test_cli_refuses_existing_out_with_exit_code_2(quick_demo):
    out, _ = quick_demo
    proc = subprocess.run(
        [sys.executable, "-m", "affordhub.cli", "demo", "--quick", "--out", str(out)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "--resume" in proc.stderr and "Traceback" not in proc.stderr
