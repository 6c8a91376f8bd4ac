"""Every stage through LeRobot's own CLIs: `lerobot-train` (vqvae -> prior -> action) on a plain LeRobot dataset,
found by plugin discovery alone, then `lerobot-eval` writing the imagined goals as predicted videos."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from test_train_loop import make_squares_dataset

from affordhub.policies.affordance import PRESETS, AffordanceConfig, AffordancePolicy

BIN = Path(sys.executable).parent
# 64x64 frames in the dataset, 32x32 for the model (the pre-processor resizes): 4x4 codes, a 2-layer prior.
TINY = dict(
    image_size=32,
    vq_hidden_channels=16,
    vq_res_channels=8,
    codebook_size=32,
    codebook_dim=8,
    prior_n_layer=2,
    prior_n_embd=32,
    prior_n_head=2,
    prior_ffn_dim=64,
    pair_min_gap_s=0.2,
    pair_goal_candidates=3,
)


def run_cli(tool: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    """Run a lerobot console script from this venv (plugins found by distribution name, no discover path)."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    result = subprocess.run([str(BIN / tool), *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"{tool} failed:\n{result.stdout[-3000:]}\n{result.stderr[-6000:]}"
    return result


def lerobot_train(out: Path, dataset: Path, *policy_args: str, steps: int = 3) -> Path:
    run_cli(
        "lerobot-train",
        *policy_args,
        "--policy.device=cpu",
        "--dataset.repo_id=local/squares",
        f"--dataset.root={dataset}",
        f"--steps={steps}",
        "--batch_size=4",
        "--num_workers=0",
        f"--save_freq={steps}",
        "--log_freq=1",
        "--env_eval_freq=0",
        f"--output_dir={out}",
        cwd=out.parent,
    )
    return out / "checkpoints" / "last" / "pretrained_model"


@pytest.fixture(scope="module")
def squares(tmp_path_factory):
    return make_squares_dataset(tmp_path_factory.mktemp("data") / "squares")


@pytest.fixture(scope="module")
def stages(squares, tmp_path_factory):
    """{stage: checkpoint folder} of vqvae -> prior -> action, each stage continuing the previous checkpoint."""
    runs = tmp_path_factory.mktemp("runs")
    vq = lerobot_train(
        runs / "vq",
        squares,
        "--policy.type=affordance",
        "--policy.stage=vqvae",
        *(f"--policy.{k}={v}" for k, v in TINY.items()),
    )
    prior = lerobot_train(runs / "prior", squares, f"--policy.path={vq}", "--policy.stage=prior")
    action = lerobot_train(
        runs / "action",
        squares,
        f"--policy.path={prior}",
        "--policy.stage=action",
        "--policy.pair_last_frame_goal=true",
    )
    return {"vqvae": vq, "prior": prior, "action": action}


def test_lerobot_finds_the_plugins_by_distribution_name():
    """A fresh interpreter that never imports affordhub: lerobot's CLI start-up registers both types."""
    code = (
        "from lerobot.utils.import_utils import register_third_party_plugins\n"
        "from lerobot.configs.policies import PreTrainedConfig\n"
        "from lerobot.envs.configs import EnvConfig\n"
        "assert 'affordance' not in PreTrainedConfig.get_known_choices()\n"
        "register_third_party_plugins()\n"
        "assert 'affordance' in PreTrainedConfig.get_known_choices(), 'policy plugin'\n"
        "assert 'affordhub' in EnvConfig.get_known_choices(), 'env plugin'\n"
        "from lerobot.processor import ProcessorStepRegistry\n"
        "ProcessorStepRegistry.get('affordhub_frame_pairs')\n"
        "from lerobot.configs.parser import load_plugin\n"
        "load_plugin('affordhub.evaluation')  # what --env.discover_packages_path=affordhub.evaluation does\n"
    )
    subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}
    )


def test_default_config_is_the_small_preset():
    assert AffordanceConfig() == AffordanceConfig.from_preset("small")
    assert AffordanceConfig().matching_preset() == "small"
    assert AffordanceConfig.from_preset("paper").matching_preset() == "paper"
    # `demo` and `cpu` are one model trained by two recipes: a config says the preset it started from
    assert AffordanceConfig.from_preset("cpu").matching_preset() == "cpu"
    assert AffordanceConfig(**PRESETS["cpu"], preset="demo").matching_preset() == "demo"
    assert AffordanceConfig(image_size=32).matching_preset() is None


def test_config_declares_the_frames_lerobot_loads():
    config = AffordanceConfig()  # the paper's gap: >= 1 s, at the 10 fps of affordhub's datasets
    assert config.observation_delta_indices == [0, 10, 20, 30, 40, 50, 60, 70, 80]
    assert config.drop_n_last_frames == 10
    assert AffordanceConfig(dataset_fps=30, pair_max_gap_s=2.0, pair_goal_candidates=3).observation_delta_indices == [
        0,
        30,
        45,
        60,
    ]
    last = AffordanceConfig(pair_last_frame_goal=True)
    assert last.observation_delta_indices[:1] == [0] and len(last.observation_delta_indices) == 2


def test_each_stage_trains_through_lerobot_train_and_loads(stages):
    before = None
    for stage, folder in stages.items():
        assert {
            "config.json",
            "model.safetensors",
            "train_config.json",
            "README.md",
            "training_metadata.json",
            "policy_preprocessor.json",
            "policy_postprocessor.json",
        } <= {p.name for p in folder.iterdir()}
        policy = AffordancePolicy.from_pretrained(folder)
        assert policy.config.stage == stage and policy.config.image_size == 32
        rows = policy.training_metadata["training"]
        assert [row["stage"] for row in rows] == list(stages)[: list(stages).index(stage) + 1]
        assert rows[-1]["steps"] == 3
        assert rows[-1]["trainer"] == "lerobot-train" and policy.training_metadata["datasets"] == ["local/squares"]
        weights = {k: v.clone() for k, v in policy.state_dict().items()}
        if before is not None:  # only the stage's own part moved; the VQ codebook (EMA) stays put after stage 1
            changed = {k.split(".")[0] for k in weights if not torch.equal(weights[k], before[k])}
            assert changed == {"prior": {"prior"}, "action": {"action_head"}}[stage]
        before = weights
    card = (stages["action"] / "README.md").read_text()
    assert "matches no preset" in card and "lerobot-train" in card


def test_affordhub_train_writes_the_same_checkpoint_as_lerobot_train(squares, stages, tmp_path):
    from safetensors.torch import load_file

    from affordhub.data import PairGap
    from affordhub.training import train_vqvae

    overrides = {k: v for k, v in TINY.items() if k != "pair_min_gap_s"}  # the gap comes from dataset_kwargs
    ours = train_vqvae(
        [squares],
        out_dir=tmp_path / "vq",
        steps=2,
        batch_size=4,
        config_overrides=overrides,
        dataset_kwargs={"gap": PairGap.seconds(0.2, None)},
        progress=False,
    ).policy_dir
    theirs = stages["vqvae"]
    assert {p.name for p in ours.iterdir()} == {p.name for p in theirs.iterdir()} - {"train_config.json"}
    ours_config, theirs_config = (json.loads((d / "config.json").read_text()) for d in (ours, theirs))
    assert ours_config == theirs_config  # features, sizes and pair gap included
    assert {k: v.shape for k, v in load_file(ours / "model.safetensors").items()} == {
        k: v.shape for k, v in load_file(theirs / "model.safetensors").items()
    }


def test_affordhub_eval_scores_a_lerobot_train_checkpoint(stages, tmp_path):
    subprocess.run(
        [
            str(BIN / "affordhub"),
            "eval",
            "--policy",
            str(stages["action"]),
            "--tasks",
            "push",
            "--episodes",
            "1",
            "--videos",
            "0",
            "--no-progress",
            "--out",
            str(tmp_path / "eval"),
        ],
        check=True,
        capture_output=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2


def test_a_lerobot_train_checkpoint_samples_goals_with_affordhub(stages, tmp_path):
    from PIL import Image

    Image.new("RGB", (48, 40), (190, 170, 140)).save(tmp_path / "scene.png")
    subprocess.run(
        [
            str(BIN / "affordhub"),
            "sample",
            "--model",
            str(stages["prior"]),
            "--image",
            str(tmp_path / "scene.png"),
            "--num",
            "2",
            "--out",
            str(tmp_path / "goals.png"),
        ],
        check=True,
        capture_output=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert Image.open(tmp_path / "goals.png").size[0] > 32 * 3


def test_lerobot_eval_writes_the_imagined_goals_as_predicted_videos(stages, tmp_path):
    out = tmp_path / "eval"
    run_cli(
        "lerobot-eval",
        f"--policy.path={stages['action']}",
        "--policy.device=cpu",
        "--policy.imagine_goals=true",
        "--env.type=affordhub",
        "--env.task=push",
        "--env.image_size=32",
        "--eval.n_episodes=2",
        "--eval.batch_size=1",
        "--eval.use_async_envs=false",
        f"--output_dir={out}",
        cwd=tmp_path,
    )
    info = json.loads((out / "eval_info.json").read_text())
    assert len(info["overall"]["predicted_video_paths"]) == len(info["per_task"]) * 2
    for task in info["per_task"]:
        videos, predicted = task["metrics"]["video_paths"], task["metrics"]["predicted_video_paths"]
        assert len(predicted) == len(videos) == 2
        for rollout, goal in zip(videos, predicted):  # next to its rollout, one frame per step, the goal held
            assert Path(goal).parent == Path(rollout).parent
            goal_frames, rollout_frames = video_frames(goal), video_frames(rollout)
            assert goal_frames.shape[1:] == (32, 32, 3) and len(goal_frames) == len(rollout_frames)
            assert goal_frames.std() > 0 and (goal_frames.astype(int) - goal_frames[:1]).__abs__().max() <= 8


def video_frames(path):
    import av
    import numpy as np

    with av.open(str(path)) as container:
        return np.stack([frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)])


def test_select_action_fills_the_prediction_slot_only_for_imagined_goals():
    torch.manual_seed(0)
    tiny = {k: v for k, v in TINY.items() if not k.startswith("pair_")}
    policy = AffordancePolicy(AffordanceConfig(device="cpu", stage="action", **tiny)).eval()
    scene = {"observation.image": torch.rand(2, 3, 32, 32), "observation.goal_image": torch.rand(2, 3, 32, 32)}
    policy.reset()
    assert policy.select_action(scene).shape == (2, 4) and policy.last_predicted_latents is None
    policy.config.imagine_goals = True
    policy.select_action(scene)
    latents = policy.last_predicted_latents
    assert latents.shape == (2, 1, 1, 4, 4)
    video = policy.decode_predicted_latents(torch.cat([latents, latents, latents], dim=2))
    assert video.shape == (3, 32, 64, 3) and video.dtype.name == "uint8"
    assert (video[:, :, :32] == video[0, :, :32]).all()  # the goal is held for the whole episode
    expected = policy.decode(policy._episode_goal_codes)[1].permute(1, 2, 0).mul(255).add(0.5).to(torch.uint8)
    assert torch.equal(torch.from_numpy(video[0, :, 32:]), expected)
