"""A checkpoint's config.json is validated before any module is built (every field that sizes memory or work is
bounded); weights must be finite and of the model's dtype kind; sampling arguments are bounded."""

import json
import resource
import shutil

import pytest
import torch
from safetensors.torch import load_file, save_file
from test_policy_packaging import tiny_policy

from affordhub.policies.affordance import AffordancePolicy
from affordhub.policies.affordance.checkpoint import CheckpointError


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    folder = tmp_path_factory.mktemp("checkpoint") / "tiny"
    tiny_policy().save_pretrained(folder)
    return folder


def with_config(saved, folder, **changes):
    shutil.copytree(saved, folder)
    config = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(json.dumps({**config, **changes}))
    return folder


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"codebook_size": 4_000_000}, r"codebook_size must be an integer in \[2, 65536\], got 4000000"),
        ({"codebook_size": 10**9}, r"codebook_size must be an integer"),
        ({"prior_n_layer": 1500}, r"prior_n_layer must be an integer in \[1, 128\]"),
        ({"image_size": -64}, r"image_size must be an integer"),
        ({"codebook_dim": 0}, r"codebook_dim must be an integer"),
        ({"ema_decay": 2.5}, r"ema_decay must be a number"),
        ({"action_hidden_dims": [10**7]}, r"action_hidden_dims must be"),
        ({"prior_copy_current": "yes"}, r"prior_copy_current"),
        ({"action_head_type": "transformer"}, r"action_head_type must be one of"),
        ({"action_keypoints": 10**6}, r"action_keypoints must be an integer"),
        ({"action_modes": 10**6}, r"action_modes must be an integer"),
        ({"codebook_size": [512]}, r"codebook_size"),
        ({"pair_goal_candidates": 1e9}, r"pair_goal_candidates"),
        ({"pair_goal_candidates": 10**9}, r"pair_goal_candidates must be an integer in \[1, 256\]"),
        ({"dataset_fps": 10**8}, r"dataset_fps must be an integer in \[1, 1000\]"),
        ({"pair_min_gap_s": 1e300}, r"pair_min_gap_s must be a number in \[0, 3600\]"),
        ({"pair_max_gap_s": -1.0}, r"pair_max_gap_s must be a number in \[0, 3600\] or null"),
        ({"image_size": 1024, "vq_num_downsamples": 0}, r"at most 64 codes a side, got 1024 / 2\*\*0 = 1024"),
    ],
)
def test_out_of_range_or_mistyped_config_values_name_the_config(saved, tmp_path, changes, message):
    folder = with_config(saved, tmp_path / "bad", **changes)
    with pytest.raises(CheckpointError, match=rf"bad/config\.json: invalid affordance config: .*{message}"):
        AffordancePolicy.from_pretrained(folder)


def test_config_that_does_not_fit_the_weights_header_allocates_nothing(saved, tmp_path):
    # In range, but about 800 MB of parameters if it were built: the safetensors header says otherwise.
    folder = with_config(
        saved, tmp_path / "big", prior_n_embd=4096, prior_n_head=4, prior_ffn_dim=4096, prior_n_layer=2
    )
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(
        CheckpointError, match=r"big/model\.safetensors: tensor prior\.\S+ has shape .* the model expects"
    ):
        AffordancePolicy.from_pretrained(folder)
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 200, f"peak memory grew by {grown_mb:.0f} MB before the mismatch was found"


def test_fewer_layers_than_the_weights_is_a_named_mismatch(saved, tmp_path):
    folder = with_config(saved, tmp_path / "layers", prior_n_layer=1)
    with pytest.raises(
        CheckpointError, match=r"layers/model\.safetensors: tensors do not match .*unexpected: prior\.blocks\.1"
    ):
        AffordancePolicy.from_pretrained(folder)


def test_non_finite_weights_are_refused_at_load(saved, tmp_path):
    folder = tmp_path / "nan"
    shutil.copytree(saved, folder)
    weights = load_file(saved / "model.safetensors")
    weights["prior.head.weight"] = torch.full_like(weights["prior.head.weight"], float("nan"))
    save_file(weights, folder / "model.safetensors")
    with pytest.raises(
        CheckpointError, match=r"nan/model\.safetensors: tensor prior\.head\.weight has NaN or infinite values"
    ):
        AffordancePolicy.from_pretrained(folder)


@pytest.mark.parametrize(
    "dtype, stored",
    [
        (torch.complex64, "C64"),  # NaN in a complex tensor passed the finite check, which looks at floats only
        (torch.int8, "I8"),
        (torch.bool, "BOOL"),
        (torch.float8_e4m3fn, "F8_E4M3"),  # torch cannot check it for NaN: a NotImplementedError before
    ],
)
def test_weights_of_another_dtype_kind_are_refused_from_the_header(saved, tmp_path, dtype, stored):
    folder = tmp_path / "dtype"
    shutil.copytree(saved, folder)
    weights = load_file(saved / "model.safetensors")
    nan = torch.full_like(weights["prior.head.weight"], float("nan"))
    weights["prior.head.weight"] = nan.to(dtype) if dtype.is_complex else weights["prior.head.weight"].to(dtype)
    save_file(weights, folder / "model.safetensors")
    with pytest.raises(
        CheckpointError,
        match=rf"dtype/model\.safetensors: tensor prior\.head\.weight is stored as {stored}, the model expects a "
        r"floating-point tensor \(float32\)",
    ):
        AffordancePolicy.from_pretrained(folder)


def test_half_precision_weights_still_load(saved, tmp_path):
    folder = tmp_path / "half"
    shutil.copytree(saved, folder)
    weights = {
        name: t.half() if t.is_floating_point() else t for name, t in load_file(saved / "model.safetensors").items()
    }
    save_file(weights, folder / "model.safetensors")
    policy = AffordancePolicy.from_pretrained(folder)
    assert policy.prior.head.weight.dtype == torch.float32


@pytest.mark.parametrize(
    "arguments, message",
    [
        ({"temperature": 1e-45}, r"temperature must be 0 \(greedy\) or a number in \[0\.001, 100\], got 1e-45"),
        ({"temperature": float("nan")}, r"temperature must be .* got nan"),
        ({"temperature": float("inf")}, r"temperature must be .* got inf"),
        ({"temperature": -1.0}, r"temperature must be"),
        ({"num_samples": 10**7}, r"num_samples must be an integer in \[1, 1024\]"),
        ({"num_samples": 0}, r"num_samples must be an integer"),
        ({"top_k": 0}, r"top_k must be an integer >= 1"),
        ({"top_p": float("nan")}, r"top_p must be a number in \(0, 1\]"),
        ({"copy_bias": float("-inf")}, r"copy_bias must be a finite number"),
    ],
)
def test_sampling_arguments_out_of_range_are_one_line_errors(saved, arguments, message):
    from affordhub.utils.bounds import SamplingError

    policy = AffordancePolicy.from_pretrained(saved)
    images = torch.rand(1, 3, policy.image_size, policy.image_size)
    with pytest.raises(SamplingError, match=message):
        policy.sample_goals(images, **{"num_samples": 1, **arguments})


def test_sampling_at_the_smallest_temperatures_gives_valid_goals(saved):
    policy = AffordancePolicy.from_pretrained(saved)
    images = torch.rand(1, 3, policy.image_size, policy.image_size)
    for temperature in (0.0, 1e-3):
        codes = policy.sample_goal_codes(images, num_samples=2, temperature=temperature)
        assert codes.min() >= 0 and codes.max() < policy.config.codebook_size


def tiny_cvae_folder(folder, **config):
    from affordhub.baselines.cvae import CVAEConfig, CVAEGoalModel

    CVAEGoalModel(CVAEConfig(image_size=16, channels=(8, 8))).save_pretrained(folder)
    if config:
        saved_config = json.loads((folder / "config.json").read_text())
        (folder / "config.json").write_text(json.dumps({**saved_config, **config}))
    return folder


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"z_dim": 10**9}, r"z_dim must be an integer in \[1, 4096\]"),
        ({"kl_warmup_steps": -5}, r"kl_warmup_steps must be an integer"),
        ({"beta": float("nan")}, r"beta must be a number"),
        ({"channels": [8, 10**6]}, r"channels must be 1 to 8 multiples of 8"),
    ],
)
def test_baseline_config_bounds_name_the_field(tmp_path, changes, message):
    from affordhub.goals import GoalSamplerError, load_goal_sampler

    folder = tiny_cvae_folder(tmp_path / "cvae", **changes)
    with pytest.raises(GoalSamplerError, match=message):
        load_goal_sampler(folder)


def test_baseline_weights_are_checked_like_the_policy(tmp_path):
    from affordhub.goals import GoalSamplerError, load_goal_sampler

    folder = tiny_cvae_folder(tmp_path / "cvae")
    weights = load_file(folder / "model.safetensors")
    name = "prior_head.weight"
    weights[name] = torch.full_like(weights[name], float("nan")).to(torch.complex64)
    save_file(weights, folder / "model.safetensors")
    with pytest.raises(GoalSamplerError, match=rf"tensor {name} is stored as C64, the model expects a floating-point"):
        load_goal_sampler(folder)
    weights[name] = torch.full(weights[name].shape, float("inf"))
    save_file(weights, folder / "model.safetensors")
    with pytest.raises(GoalSamplerError, match=rf"tensor {name} has NaN or infinite values"):
        load_goal_sampler(folder)


def test_baseline_sampling_refuses_a_vanishing_temperature(tmp_path):
    from affordhub.goals import load_goal_sampler
    from affordhub.utils.bounds import SamplingError

    sampler = load_goal_sampler(tiny_cvae_folder(tmp_path / "cvae"))
    with pytest.raises(SamplingError, match="temperature must be"):
        sampler.sample_goals(torch.rand(1, 3, 16, 16), num_samples=2, temperature=float("nan"))


def test_eval_refuses_a_policy_whose_action_head_was_never_trained(saved, tmp_path, capsys):
    from affordhub.cli import main

    code = main(
        [
            "eval",
            "--policy",
            str(saved),
            "--tasks",
            "push",
            "--episodes",
            "1",
            "--no-progress",
            "--out",
            str(tmp_path / "eval"),
        ]
    )
    err = capsys.readouterr().err
    assert (
        code == 2
        and err.count("\n") == 1
        and "action head was never trained (stage 'prior')" in err
        and str(saved) in err
    )
    assert not (tmp_path / "eval" / "eval_info.json").exists()


def test_sample_scales_16_bit_greyscale_input(tmp_path):
    import numpy as np
    from PIL import Image

    from affordhub.commands.sample import _load_image

    grey16 = np.full((32, 32), 32768, np.uint16)  # mid-grey in 16 bits
    Image.fromarray(grey16).save(tmp_path / "grey16.png")
    assert Image.open(tmp_path / "grey16.png").mode == "I;16"
    image = _load_image(tmp_path / "grey16.png", 32)
    assert image.shape == (1, 3, 32, 32) and abs(float(image.mean()) - 0.5) < 0.01  # not saturated to white
