"""Training on a tiny LeRobot dataset of moving squares: losses fall, runs resume exactly, the CLI wraps it."""

import json

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from affordhub.cli import main as cli_main
from affordhub.data import PairGap
from affordhub.policies.affordance import AffordancePolicy
from affordhub.training import TrainingError, train_prior, train_vqvae

# 32x32 inputs -> 8x8 codes; a 2-layer prior over 128 tokens
TINY = dict(
    image_size=32,
    vq_hidden_channels=32,
    vq_res_channels=16,
    codebook_size=64,
    codebook_dim=16,
    prior_n_layer=2,
    prior_n_embd=64,
    prior_n_head=4,
    prior_ffn_dim=128,
)
DATA = {"gap": PairGap.seconds(0.2, None), "holdout_fraction": 0.25}


def make_squares_dataset(root, episodes=8, length=12, size=64, seed=0):
    """Episodes of one coloured square sliding right across a table (LeRobot v3, PNG frames)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    rng = np.random.default_rng(seed)
    image = {"dtype": "image", "shape": (size, size, 3), "names": ["height", "width", "channels"]}
    features = {"observation.image": image, "action": {"dtype": "float32", "shape": (4,), "names": None}}
    dataset = LeRobotDataset.create(repo_id="local/squares", fps=10, root=root, features=features, use_videos=False)
    colours = np.array([[220, 40, 40], [40, 200, 40], [40, 60, 220]], np.uint8)
    for episode in range(episodes):
        y, x0 = int(rng.integers(4, size - 16)), int(rng.integers(0, size // 2 - 12))
        for t in range(length):
            frame = np.empty((size, size, 3), np.uint8)
            frame[:] = (190, 170, 140)  # table colour
            frame[y : y + 12, x0 + 2 * t : x0 + 2 * t + 12] = colours[episode % 3]
            dataset.add_frame(
                {"observation.image": frame, "action": np.array([0.2, 0, 0, 0], np.float32), "task": "push the square"}
            )
        dataset.save_episode()
    dataset.finalize()
    return root


@pytest.fixture(scope="module")
def squares(tmp_path_factory):
    return make_squares_dataset(tmp_path_factory.mktemp("data") / "squares")


@pytest.fixture(scope="module")
def vqvae_run(squares, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "vq"
    return train_vqvae(
        [squares],
        out_dir=out,
        steps=40,
        batch_size=8,
        config_overrides=TINY,
        dataset_kwargs=DATA,
        progress=False,
        log_every=1,
        eval_every=20,
    )


def train_losses(run_dir):
    lines = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [line["loss"] for line in lines if line["split"] == "train"]


def test_vqvae_learns_and_writes_a_policy_folder(vqvae_run):
    losses = train_losses(vqvae_run.out_dir)
    assert np.mean(losses[-5:]) < 0.7 * np.mean(losses[:5])
    assert {"psnr", "ssim", "codebook_usage", "codebook_perplexity"} <= set(vqvae_run.metrics)
    assert vqvae_run.metrics["psnr"] > 15
    assert vqvae_run.policy_dir == vqvae_run.out_dir / "policy"
    policy = AffordancePolicy.from_pretrained(vqvae_run.policy_dir)
    assert policy.config.stage == "vqvae" and policy.training_metadata["metrics"]["psnr"] == vqvae_run.metrics["psnr"]
    assert (vqvae_run.out_dir / "reconstructions.png").exists()
    with pytest.raises(RuntimeError, match="no trained prior"):
        policy.sample_goals(torch.rand(1, 3, 32, 32))


def test_prior_learns_and_ends_with_a_complete_policy(squares, vqvae_run, tmp_path):
    result = train_prior(
        vqvae_run.out_dir,
        [squares],
        out_dir=tmp_path / "prior",
        steps=24,
        batch_size=8,
        config_overrides=TINY,
        dataset_kwargs=DATA,
        progress=False,
        log_every=1,
        eval_every=12,
        save_every=24,
    )
    losses = train_losses(result.out_dir)
    assert np.mean(losses[-5:]) < 0.8 * np.mean(losses[:5])
    assert result.metrics["bits_per_code"] < np.log2(TINY["codebook_size"])  # better than uniform
    policy = AffordancePolicy.from_pretrained(result.out_dir / "policy")
    assert policy.config.stage == "prior"
    # the frozen VQ-VAE is the stage-1 one, tensor for tensor
    stage1 = load_file(vqvae_run.policy_dir / "model.safetensors")
    stage2 = load_file(result.policy_dir / "model.safetensors")
    assert all(torch.equal(stage1[k], stage2[k]) for k in stage1 if k.startswith("vqvae."))
    metadata = policy.training_metadata
    assert [t["stage"] for t in metadata["training"]] == ["vqvae", "prior"]
    assert {"psnr", "bits_per_code"} <= set(metadata["metrics"])
    goals = policy.sample_goals(torch.rand(2, 3, 32, 32), num_samples=3, generator=torch.Generator().manual_seed(0))
    assert goals.shape == (2, 3, 3, 32, 32)
    assert (result.out_dir / "samples.png").exists()


def test_resume_continues_exactly(squares, tmp_path):
    kwargs = dict(batch_size=4, config_overrides=TINY, dataset_kwargs=DATA, progress=False, save_every=3)
    straight = train_vqvae([squares], out_dir=tmp_path / "a", steps=6, **kwargs)
    train_vqvae([squares], out_dir=tmp_path / "b", steps=3, **kwargs)
    with pytest.raises(TrainingError, match="already exists"):
        train_vqvae([squares], out_dir=tmp_path / "b", steps=6, **kwargs)
    resumed = train_vqvae([squares], out_dir=tmp_path / "b", steps=6, resume=True, **kwargs)
    assert resumed.steps == straight.steps == 6
    a = load_file(straight.policy_dir / "model.safetensors")
    b = load_file(resumed.policy_dir / "model.safetensors")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    again = train_vqvae([squares], out_dir=tmp_path / "b", steps=6, resume=True, **kwargs)  # finished: a no-op
    assert again.steps == 6 and again.metrics == resumed.metrics


def test_a_seeded_prior_run_does_not_depend_on_what_ran_before(squares, vqvae_run, tmp_path):
    weights = []
    for history in (1, 2):  # a different global RNG state before each run, as after different earlier work
        torch.manual_seed(history)
        torch.rand(history * 100)
        result = train_prior(
            vqvae_run.out_dir,
            [squares],
            out_dir=tmp_path / f"after{history}",
            steps=2,
            batch_size=4,
            config_overrides=TINY,
            dataset_kwargs=DATA,
            progress=False,
        )
        weights.append(load_file(result.policy_dir / "model.safetensors"))
    a, b = weights
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_cli_trains_and_reports_user_errors(squares, vqvae_run, tmp_path, capsys):
    out = tmp_path / "cli_vq"
    args = [
        "train",
        "vqvae",
        "--dataset",
        str(squares),
        "--steps",
        "2",
        "--batch-size",
        "4",
        "--out",
        str(out),
        "--image-size",
        "32",
        "--min-gap",
        "0.2",
        "--no-progress",
    ]
    assert cli_main(args) == 0
    assert "policy folder:" in capsys.readouterr().out and (out / "policy" / "model.safetensors").exists()
    assert cli_main(args) == 2  # the run exists and --resume was not given
    assert "already exists" in capsys.readouterr().err
    assert (
        cli_main(
            [
                *args[:9],
                str(tmp_path / "cli_last"),
                "--image-size",
                "32",
                "--last-frame-goal",
                "--hflip",
                "--no-progress",
            ]
        )
        == 0
    )
    assert (tmp_path / "cli_last" / "policy" / "model.safetensors").exists()
    assert cli_main(args) == 2
    assert "already exists" in capsys.readouterr().err
    assert (
        cli_main(
            [
                "train",
                "prior",
                "--vqvae",
                str(tmp_path / "missing"),
                "--dataset",
                str(squares),
                "--steps",
                "2",
                "--out",
                str(tmp_path / "p"),
            ]
        )
        == 2
    )
    assert "missing" in capsys.readouterr().err
    assert (
        cli_main(
            ["train", "vqvae", "--dataset", str(tmp_path / "nodata"), "--steps", "2", "--out", str(tmp_path / "q")]
        )
        == 2
    )
    assert "nodata" in capsys.readouterr().err


def test_augmentation_applies_to_training_pairs_only(squares):
    from affordhub.training.loop import _pair_dataset

    kwargs = {**DATA, "hflip": True, "channel_shuffle": True}
    train, holdout = (
        _pair_dataset([squares], "train", 0, 32, kwargs),
        _pair_dataset([squares], "holdout", 0, 32, kwargs),
    )
    assert train.hflip and train.channel_shuffle
    assert not holdout.hflip and not holdout.channel_shuffle


def test_cli_config_overrides_and_first_last_pairs(squares, tmp_path, capsys):
    out = tmp_path / "cli_set"
    args = [
        "train",
        "vqvae",
        "--dataset",
        str(squares),
        "--steps",
        "2",
        "--batch-size",
        "4",
        "--out",
        str(out),
        "--image-size",
        "32",
        "--first-last-goal",
        "--set",
        "codebook_size=16",
        "--set",
        "commitment_beta=0.5",
        "--no-progress",
    ]
    assert cli_main(args) == 0
    config = json.loads((out / "policy" / "config.json").read_text())
    assert config["codebook_size"] == 16 and config["commitment_beta"] == 0.5
    bad = ["train", "vqvae", "--dataset", str(squares), "--steps", "2", "--out", str(tmp_path / "bad")]
    assert cli_main([*bad, "--set", "no_such_field=1"]) == 2
    assert "AffordanceConfig field" in capsys.readouterr().err
    assert cli_main([*bad, "--preset", "huge"]) == 2
    assert "unknown preset 'huge'; choose one of ['cpu', 'demo', 'paper', 'small']" in capsys.readouterr().err
    assert cli_main([*bad, "--last-frame-goal", "--first-last-goal"]) == 2
    assert "exclude each other" in capsys.readouterr().err
    assert cli_main([*bad, "--last-frame-goal", "--start-goal", "0.5"]) == 2
    assert "exclude each other" in capsys.readouterr().err


def test_each_recipe_trains_its_preset_in_a_few_steps(squares, tmp_path):
    import dataclasses

    from affordhub.data import PairGap
    from affordhub.policies.affordance import PRESETS, AffordancePolicy
    from affordhub.training import RECIPES, get_recipe, train_recipe
    from affordhub.training.recipes import pair_flags, recipe_commands

    assert set(RECIPES) == {"demo", "cpu"} <= set(PRESETS)  # a recipe is how the preset of its name is trained
    assert get_recipe("cpu").prior_steps > get_recipe("demo").prior_steps and PRESETS["cpu"] == PRESETS["demo"]
    with pytest.raises(ValueError, match="unknown recipe"):
        get_recipe("huge")
    for name, recipe in RECIPES.items():
        few = dataclasses.replace(recipe, vqvae_steps=2, vqvae_batch_size=2, prior_steps=2, prior_batch_size=2)
        result = train_recipe(few, [squares], tmp_path / name, progress=False)
        loaded = AffordancePolicy.from_pretrained(result.policy_dir)
        assert result.steps == 2 and loaded.config.stage == "prior"
        card = (result.policy_dir / "README.md").read_text()
        assert loaded.config.matching_preset() == name and f"# Affordance model ({name} preset)" in card
        commands = recipe_commands(recipe)
        assert f"--episodes {recipe.sim_episodes}" in commands[0] and f"--steps {recipe.prior_steps}" in commands[2]
        for command, stage in zip(commands[1:], ("vqvae", "prior")):
            assert f"--preset {name} " in command and "--set" not in command
            assert pair_flags(recipe.pair_options(stage)["gap"]) in command
    assert PRESETS["cpu"]["prior_move_radius"] == 8
    assert pair_flags(PairGap.start(0.5)) == " --start-goal 0.5" and pair_flags(PairGap.last()) == " --last-frame-goal"
    assert pair_flags(PairGap.seconds(1.0, 2.5)) == " --min-gap 1 --max-gap 2.5"
    with pytest.raises(ValueError, match="not 'action'"):
        get_recipe("demo").pair_options("action")


def test_a_prior_with_a_change_plan_trains_reports_its_bits_and_round_trips(squares, vqvae_run, tmp_path):
    result = train_prior(
        vqvae_run.out_dir,
        [squares],
        out_dir=tmp_path / "planned",
        steps=48,
        batch_size=8,
        config_overrides={**TINY, "prior_plan_cells": 2, "prior_plan_threshold": 0.02},
        dataset_kwargs=DATA,
        progress=False,
        log_every=1,
        eval_every=24,
        save_every=48,
    )
    losses = train_losses(result.out_dir)
    assert np.mean(losses[-5:]) < 0.8 * np.mean(losses[:5])
    lines = [json.loads(line) for line in (result.out_dir / "metrics.jsonl").read_text().splitlines()]
    plan_bits = [line["plan_bits"] for line in lines if line["split"] == "train"]
    assert np.mean(plan_bits[-8:]) < np.mean(plan_bits[:8]) - 0.5  # the plan head learns where the square moves
    # held out: reported, but 2 episodes of squares at new places are too few for it to fall within 48 steps
    assert 0 < result.metrics["plan_bits"] < np.inf
    policy = AffordancePolicy.from_pretrained(result.out_dir / "policy")
    assert policy.config.prior_plan_cells == 2 and policy.prior.config.plan_cells == 2
    assert "names the 2 cells where the scene changes most" in (result.policy_dir / "README.md").read_text()
    trained = load_file(result.policy_dir / "model.safetensors")
    assert torch.equal(policy.prior.plan_key.weight, trained["prior.plan_key.weight"])
    images = torch.rand(2, 3, 32, 32)
    a = policy.sample_goals(images, num_samples=3, generator=torch.Generator().manual_seed(0))
    b = policy.sample_goals(images, num_samples=3, generator=torch.Generator().manual_seed(0))
    assert a.shape == (2, 3, 3, 32, 32) and torch.equal(a, b)
