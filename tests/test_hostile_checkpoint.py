"""Issue 10 (4, 11): a checkpoint's config.json is validated before any module is built; weights must be finite."""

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
