"""The evaluator runs a policy in the action mode its folder records, refuses another, and reports interactions."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from affordhub.evaluation import PolicyLoadError, evaluate, parse_policy_spec
from affordhub.evaluation.lerobot_env import AffordhubEnvConfig, policy_action_mode
from affordhub.policies.affordance.configuration_affordance import AffordanceConfig


def save_config(directory, **fields):
    """A policy folder with only its config.json, as after the action stage (parse_policy_spec reads no weights)."""
    directory.mkdir(parents=True)
    AffordanceConfig.from_preset("small", stage="action", **fields)._save_pretrained(directory)
    return directory


def test_policy_folder_records_its_action_mode_and_a_mismatch_is_refused(tmp_path):
    position = save_config(tmp_path / "position", action_mode="position")
    assert json.loads((position / "config.json").read_text())["action_mode"] == "position"
    assert parse_policy_spec(str(position)).action_mode == "position"
    assert parse_policy_spec(str(position), action_mode="position").action_mode == "position"
    with pytest.raises(PolicyLoadError, match="trained with action_mode='position'.*'delta'"):
        parse_policy_spec(str(position), action_mode="delta")
    delta = save_config(tmp_path / "delta")
    assert parse_policy_spec(str(delta)).action_mode == "delta"
    with pytest.raises(PolicyLoadError, match="refusing"):
        evaluate(str(delta), ["push"], episodes=1, seed=0, workers=1, out=tmp_path / "out", action_mode="position")
    assert not (tmp_path / "out").exists()
    with pytest.raises(ValueError, match="action_mode"):
        AffordanceConfig(action_mode="velocity")
    assert parse_policy_spec("scripted", action_mode="position").action_mode == "position"
    assert parse_policy_spec("random").action_mode == "delta"


def test_lerobot_env_config_takes_the_policy_mode_and_refuses_another(tmp_path, monkeypatch):
    position = save_config(tmp_path / "position", action_mode="position")
    assert policy_action_mode(str(position)) == "position" and policy_action_mode(None) is None
    monkeypatch.setattr(sys, "argv", ["lerobot-eval", f"--policy.path={position}", "--env.type=affordhub"])
    config = AffordhubEnvConfig(task="push")
    assert config.action_mode == "position" and config.fps == 2
    assert config.gym_kwargs["action_mode"] == "position"
    with pytest.raises(PolicyLoadError, match="refusing"):
        AffordhubEnvConfig(task="push", action_mode="delta")
    monkeypatch.setattr(sys, "argv", ["lerobot-eval"])
    assert AffordhubEnvConfig(task="push").action_mode == "delta"
    assert AffordhubEnvConfig(task="push", action_mode="position").action_mode == "position"


def test_eval_in_position_mode_reports_interaction_statistics(tmp_path, capsys):
    from affordhub.cli import main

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
            "0",
            "--action-mode",
            "position",
            "--no-progress",
            "--out",
            str(tmp_path / "eval"),
        ]
    )
    assert code == 0
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["config"]["action_mode"] == "position" and info["overall"]["pc_success"] == 100.0
    push, stack = info["per_group"]["push"]["interaction"], info["per_group"]["stack"]["interaction"]
    assert push["episodes"] == 2 and push["moved"] == 1.0 and push["stacked"] == 0.0
    assert stack["lifted"] == 1.0 and stack["stacked"] == 1.0
    assert all(ep["interaction"]["moved"] for ep in info["per_episode"])
    out = capsys.readouterr().out
    assert "interaction: moved 100%" in out
    assert "position actions" in (tmp_path / "eval" / "results.md").read_text()


def test_position_mode_episodes_have_table2s_length_in_every_front_end():
    """`affordhub eval`, `experiment table2` and `lerobot-eval` build the same envs: an explored (position-mode) policy
    gets Table II's 25 steps everywhere, so its `affordhub eval` score is its Table II row; delta mode keeps the task's
    length."""
    from affordhub.evaluation.envs import POSITION_EPISODE_STEPS, PandaSuite
    from affordhub.evaluation.lerobot_env import make_task_env
    from affordhub.exploration.evaluation import EVAL_EPISODE_STEPS
    from affordhub.sim.registry import task_info

    assert POSITION_EPISODE_STEPS == EVAL_EPISODE_STEPS == 25
    for task in ("push", "stack"):
        position = PandaSuite().make_env(task, 0, 32, action_mode="position")
        assert position.spec.max_episode_steps == 25
        position.reset(seed=0)
        steps, done = 0, False
        while not done:  # the hand parked over the middle of the table reaches no test goal: the time limit ends it
            _, _, terminated, truncated, _ = position.step(np.zeros(position.action_space.shape, np.float32))
            steps, done = steps + 1, terminated or truncated
        assert steps == 25 and truncated
        position.close()
        lerobot_env = make_task_env(task, 0, 32, "position")
        assert lerobot_env.spec.max_episode_steps == 25
        lerobot_env.close()
        delta = PandaSuite().make_env(task, 0, 32)
        assert delta.spec.max_episode_steps == task_info(task).max_episode_steps > 25
        delta.close()
