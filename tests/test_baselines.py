"""CVAE / Pix2Pix goal models: training through the CLI, packaging (folder, offline HF cache), sampling, safety."""

import pytest
import torch
from test_goals import put_in_hf_cache

from affordhub.baselines import CVAEConfig, CVAEGoalModel, Pix2PixConfig, Pix2PixGoalModel
from affordhub.cli import main as cli_main
from affordhub.goals import GoalSampler, GoalSamplerError, load_goal_sampler


@pytest.fixture(scope="module")
def simdata(tmp_path_factory):
    from dataset_builders.sim import generate

    root = tmp_path_factory.mktemp("simdata") / "sim"
    generate(root, episodes=4, seed=1, workers=1, progress=False, image_format="png", size=32)
    return root


@pytest.mark.parametrize("kind", ["cvae", "pix2pix"])
def test_train_through_the_cli_then_sample_and_reload(kind, simdata, tmp_path, capsys, monkeypatch):
    from huggingface_hub import constants

    out = tmp_path / "run"
    assert (
        cli_main(
            [
                "train",
                kind,
                "--dataset",
                str(simdata),
                "--steps",
                "6",
                "--batch-size",
                "4",
                "--image-size",
                "32",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    assert "goal model" in capsys.readouterr().out
    assert sorted(p.name for p in (out / "model").iterdir()) == ["README.md", "config.json", "model.safetensors"]
    assert (out / "preview.png").is_file() and (out / "metrics.jsonl").read_text()
    sampler = load_goal_sampler(out / "model")
    assert isinstance(sampler, GoalSampler) and sampler.image_size == 32
    images = torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    goals = sampler.sample_goals(images, num_samples=3, generator=torch.Generator().manual_seed(5))
    assert goals.shape == (2, 3, 3, 32, 32) and 0 <= goals.min() and goals.max() <= 1
    assert torch.equal(goals, sampler.sample_goals(images, num_samples=3, generator=torch.Generator().manual_seed(5)))
    assert not torch.equal(goals[:, 0], goals[:, 1])  # z (cvae) / dropout (pix2pix) make samples differ
    put_in_hf_cache(out / "model", tmp_path / "hub", f"someone/{kind}-tiny")
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "hub"))
    cached = load_goal_sampler(f"someone/{kind}-tiny")
    assert torch.equal(cached.sample_goals(images, num_samples=3, generator=torch.Generator().manual_seed(5)), goals)
    grid = tmp_path / "grid.png"
    assert (
        cli_main(
            [
                "sample",
                "--model",
                str(out / "model"),
                "--image",
                str(_scene(tmp_path)),
                "--num",
                "2",
                "--out",
                str(grid),
            ]
        )
        == 0
        and grid.is_file()
    )
    assert (
        cli_main(
            [
                "sample",
                "--model",
                str(out / "model"),
                "--image",
                str(_scene(tmp_path)),
                "--top-k",
                "3",
                "--out",
                str(grid),
            ]
        )
        == 2
    )
    assert "apply to the affordance policy only" in capsys.readouterr().err
    assert cli_main(["train", kind, "--dataset", str(simdata), "--steps", "1", "--out", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err


def _scene(tmp_path):
    import numpy as np
    from PIL import Image

    path = tmp_path / "scene.png"
    Image.fromarray(np.full((40, 40, 3), 120, np.uint8)).save(path)
    return path


def test_only_safetensors_load_and_mismatches_are_named(tmp_path):
    folder = tmp_path / "cvae"
    CVAEGoalModel(CVAEConfig(image_size=32, channels=(32, 64, 128))).save_pretrained(folder)
    (folder / "model.safetensors").rename(folder / "pytorch_model.bin")  # a pickle-era checkpoint is refused
    with pytest.raises(GoalSamplerError, match="model.safetensors: file not found"):
        load_goal_sampler(folder)
    other = tmp_path / "pix2pix"
    Pix2PixGoalModel(Pix2PixConfig(image_size=32, ngf=8)).save_pretrained(other)
    config = (other / "config.json").read_text().replace('"ngf": 8', '"ngf": 16')
    (other / "config.json").write_text(config)
    with pytest.raises(GoalSamplerError, match="cannot load the pix2pix goal model"):
        load_goal_sampler(other)
    with pytest.raises(ValueError, match="power of two"):
        CVAEGoalModel(CVAEConfig(image_size=48, channels=(32, 64, 128)))
