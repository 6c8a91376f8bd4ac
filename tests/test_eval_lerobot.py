"""The Panda tasks run under LeRobot's own evaluator (`lerobot-eval`'s `eval_main`), offline, in-process."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from test_eval_policies import IMAGE, save_probe

from affordhub.evaluation.lerobot_env import AffordhubEnvConfig, GoalImageToPolicyFormat
from affordhub.keys import OBS_GOAL_IMAGE


def test_goal_image_step_matches_the_policy_layout():
    raw = torch.arange(2 * 4 * 4 * 3, dtype=torch.float32).reshape(2, 4, 4, 3) % 256
    out = GoalImageToPolicyFormat().observation({OBS_GOAL_IMAGE: raw, "observation.state": torch.zeros(2, 4)})
    assert out[OBS_GOAL_IMAGE].shape == (2, 3, 4, 4)
    assert torch.equal(out[OBS_GOAL_IMAGE][1, 2], raw[1, :, :, 2] / 255.0)


def test_env_config_rejects_unknown_tasks():
    with pytest.raises(ValueError, match="unknown task"):
        _ = AffordhubEnvConfig(task="push,fly").tasks


def test_lerobot_eval_runs_a_pretrained_policy_on_the_panda_tasks(tmp_path):
    from lerobot.configs.default import EvalConfig
    from lerobot.configs.eval import EvalPipelineConfig
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.scripts.lerobot_eval import eval_main

    directory = save_probe(tmp_path / "probe")
    policy_cfg = PreTrainedConfig.from_pretrained(directory)
    policy_cfg.pretrained_path = Path(directory)
    cfg = EvalPipelineConfig(
        env=AffordhubEnvConfig(task="push", image_size=IMAGE),
        eval=EvalConfig(n_episodes=1, batch_size=1, use_async_envs=False),
        policy=policy_cfg,
        output_dir=tmp_path / "eval",
        seed=0,
    )
    cfg.policy.device = "cpu"
    eval_main(cfg)
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert [(t["task_group"], t["task_id"]) for t in info["per_task"]] == [("push", 0), ("push", 1)]
    assert info["per_group"]["push"]["n_episodes"] == 2 and info["overall"]["pc_success"] == 0.0
    assert all(Path(p).is_file() for p in info["overall"]["video_paths"])
