"""`affordhub sample`: a grid of the input then the goals, individual PNGs, one-line errors."""

import numpy as np
import pytest
import torch
from PIL import Image

from affordhub.cli import main as cli_main
from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy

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
)


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp("model") / "policy"
    AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="prior", **TINY)).save_pretrained(folder)
    return folder


@pytest.fixture
def scene(tmp_path):
    image = np.full((48, 48, 3), (190, 170, 140), np.uint8)  # resized to the model's 32x32 by the CLI
    image[10:20, 10:20] = (220, 40, 40)
    path = tmp_path / "scene.png"
    Image.fromarray(image).save(path)
    return path


def test_sample_writes_grid_and_individual_goals(model_dir, scene, tmp_path, capsys):
    out = tmp_path / "goals.png"
    args = [
        "sample",
        "--model",
        str(model_dir),
        "--image",
        str(scene),
        "--num",
        "3",
        "--seed",
        "1",
        "--out",
        str(out),
        "--individual",
        str(tmp_path / "each"),
    ]
    assert cli_main(args) == 0
    grid = np.asarray(Image.open(out))
    assert grid.shape == (32 + 4, 4 * (32 + 2) + 2, 3)  # one row: input + 3 goals, 2 px padding
    goals = sorted((tmp_path / "each").glob("goal_*.png"))
    assert [p.name for p in goals] == ["goal_00.png", "goal_01.png", "goal_02.png"]
    # the grid's second cell is the first goal, and the run is reproducible for a seed
    assert np.array_equal(grid[2:34, 36:68], np.asarray(Image.open(goals[0])))
    assert cli_main(args[:-2]) == 0
    assert np.array_equal(np.asarray(Image.open(out)), grid)
    assert "sampled 3 goals" in capsys.readouterr().out


def test_sample_errors_are_one_line(model_dir, scene, tmp_path, capsys):
    bad_image = tmp_path / "not_an_image.png"
    bad_image.write_text("hello")
    assert (
        cli_main(["sample", "--model", str(model_dir), "--image", str(bad_image), "--out", str(tmp_path / "o.png")])
        == 2
    )
    err = capsys.readouterr().err
    assert "not_an_image.png: cannot read the image" in err and "Traceback" not in err
    assert (
        cli_main(
            ["sample", "--model", str(tmp_path / "nothing"), "--image", str(scene), "--out", str(tmp_path / "o.png")]
        )
        == 2
    )
    assert "nothing: no such goal model folder" in capsys.readouterr().err
    assert not (tmp_path / "o.png").exists()


def test_sample_centre_crops_a_wide_image_like_the_builders(model_dir, tmp_path):
    from affordhub.utils.images import center_crop_resize

    wide = np.full((48, 80, 3), (150, 150, 150), np.uint8)
    wide[:, :16], wide[:, -16:] = (230, 30, 30), (30, 30, 230)  # side bands the centre crop removes
    Image.fromarray(wide).save(tmp_path / "wide.png")
    out = tmp_path / "goals.png"
    assert (
        cli_main(
            [
                "sample",
                "--model",
                str(model_dir),
                "--image",
                str(tmp_path / "wide.png"),
                "--num",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert np.array_equal(np.asarray(Image.open(out))[2:34, 2:34], center_crop_resize(wide, 32))
