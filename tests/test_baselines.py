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


@pytest.mark.parametrize(
    ("kind", "overrides", "loss_key"),
    [
        ("cvae", {"kl_warmup_steps": 10, "free_bits": 0.5}, "reconstruction"),
        ("pix2pix", {"ngf": 8, "ndf": 8, "lambda_l1": 10.0}, "g_l1"),
    ],
)
def test_training_loss_goes_down_on_a_toy_set(kind, overrides, loss_key, simdata, tmp_path):
    import json

    from affordhub.baselines import train_goal_model

    out = tmp_path / kind
    train_goal_model(
        kind,
        [simdata],
        out,
        steps=40,
        batch_size=4,
        lr=1e-3,
        image_size=32,
        progress=False,
        log_every=5,
        hflip=False,
        config_overrides=overrides,
    )
    logs = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [entry["step"] for entry in logs] == list(range(5, 41, 5))
    first, last = logs[0][loss_key], min(entry[loss_key] for entry in logs[-3:])
    assert last < 0.8 * first, (first, last)
    config = json.loads((out / "model" / "config.json").read_text())
    assert {k: config[k] for k in overrides} == overrides


def _tiny_models():
    return [
        CVAEGoalModel(CVAEConfig(image_size=32, channels=(16, 16, 16), z_dim=4, free_bits=0.5, kl_warmup_steps=7)),
        Pix2PixGoalModel(Pix2PixConfig(image_size=32, ngf=8, ndf=8, lambda_l1=10.0, dropout_blocks=2)),
    ]


@pytest.mark.parametrize("model", _tiny_models(), ids=["cvae", "pix2pix"])
def test_different_seeds_give_different_goals(model):
    images = torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    first = model.sample_goals(images, num_samples=4, generator=torch.Generator().manual_seed(1))
    second = model.sample_goals(images, num_samples=4, generator=torch.Generator().manual_seed(2))
    assert first.shape == (2, 4, 3, 32, 32) and 0 <= first.min() and first.max() <= 1
    assert (first - second).abs().mean() > 0
    pairwise = (first[:, :, None] - first[:, None]).pow(2).mean(dim=(3, 4, 5)).sqrt()  # (B, N, N) RMSE
    diversity = pairwise.sum(dim=(1, 2)) / (4 * 3)
    assert (diversity > 0).all()


@pytest.mark.parametrize("model", _tiny_models(), ids=["cvae", "pix2pix"])
def test_config_with_the_anti_collapse_settings_round_trips(model, tmp_path):
    import dataclasses
    import json

    model.save_pretrained(tmp_path / "model")
    assert {"config.json", "model.safetensors"} <= {p.name for p in (tmp_path / "model").iterdir()}
    saved = json.loads((tmp_path / "model" / "config.json").read_text())
    expected = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(model.config).items()}
    assert saved == expected
    loaded = load_goal_sampler(tmp_path / "model")
    assert type(loaded) is type(model) and loaded.config == model.config
    images = torch.rand(1, 3, 32, 32, generator=torch.Generator().manual_seed(3))
    assert torch.equal(
        loaded.sample_goals(images, num_samples=2, generator=torch.Generator().manual_seed(4)),
        model.eval().sample_goals(images, num_samples=2, generator=torch.Generator().manual_seed(4)),
    )


def test_the_decoder_predicts_the_difference_and_sees_z_at_every_scale():
    config = CVAEConfig(image_size=32, channels=(16, 16, 16), z_dim=4)
    assert config.predict_difference and config.z_every_scale
    model = CVAEGoalModel(config).eval()
    with torch.no_grad():
        model.to_image.weight.zero_()
        model.to_image.bias.zero_()
    images = torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    # A zero difference is the input itself, whatever z.
    assert torch.allclose(model.sample_goals(images, num_samples=2)[:, 0], images)
    assert all(up[0].in_channels >= 4 for up in model.ups)
    with pytest.raises(ValueError, match="predict_difference must be true or false"):
        CVAEConfig(predict_difference="yes")


def test_baseline_settings_on_the_command_line_are_checked(simdata, tmp_path, capsys):
    base = ["train", "cvae", "--dataset", str(simdata), "--steps", "1", "--image-size", "32", "--no-progress"]
    assert cli_main([*base, "--out", str(tmp_path / "a"), "--set", "no_such_field=1"]) == 2
    assert "CVAEConfig field" in capsys.readouterr().err
    assert cli_main([*base, "--out", str(tmp_path / "b"), "--set", "free_bits=-1"]) == 2
    assert "free_bits" in capsys.readouterr().err
    assert cli_main([*base, "--out", str(tmp_path / "c"), "--pairs", "last", "--set", "free_bits=0.25"]) == 0
    import json

    assert json.loads((tmp_path / "c" / "model" / "config.json").read_text())["free_bits"] == 0.25
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["pairs"] == "last"
