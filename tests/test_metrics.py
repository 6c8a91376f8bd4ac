"""Goal-quality metrics: known answers on constructed goals of real simulator scenes, and `affordhub metrics`."""

import json

import numpy as np
import pytest
import torch

from affordhub.cli import main as cli_main
from affordhub.metrics import make_scenes, score_goals, summarize
from affordhub.metrics.evaluate import COPY_ROW, PAIRS_ROW, SamplingOptions, sample_scene_goals
from affordhub.metrics.goal_quality import MOVED_METRES, score_scene
from affordhub.metrics.segmentation import (
    COLOR_TOLERANCE,
    find_objects,
    metres_per_pixel,
    rendered_palette,
    segment,
)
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
def palette():
    return rendered_palette(64)


@pytest.fixture(scope="module")
def scenes():
    return make_scenes(3, seed=7, bank_size=24)


def _moved_configuration(scene, stacked: bool):
    """A bank entry in which one object moved >= 4 cm onto the table (stacked=False) or onto another object."""
    for image, poses in zip(scene.bank, scene.bank_poses):
        moved = np.linalg.norm(poses[:, :2] - scene.start_poses[:, :2], axis=1)
        lifted = poses[:, 2] - scene.start_poses[:, 2] > 0.02
        if moved.max() >= 0.04 and lifted.any() == stacked:
            return image, poses
    pytest.skip("no such configuration in this bank")


def _paint(image, palette, color, rgb):
    """The image with every pixel of object colour `color` (and its 1-px rim) set to `rgb`."""
    import cv2

    mask = (segment(image, palette) == palette.names.index(color)).astype(np.uint8)
    mask = cv2.dilate(mask, np.ones((3, 3), np.uint8)).astype(bool)
    painted = image.copy()
    painted[mask] = rgb
    return painted


def test_scenes_have_held_out_cubes_and_distinct_colours(scenes):
    for scene in scenes:
        assert len(set(scene.colors)) == len(scene.colors) in (2, 3)
        assert {"red", "blue"} & set(scene.colors)
        assert scene.image.shape == (64, 64, 3) and scene.bank.shape == (24, 64, 64, 3)


def test_seen_object_scenes_hold_only_objects_training_shows():
    from affordhub.metrics.scenes import HELD_OUT_OBJECTS

    seen = make_scenes(3, seed=7, bank_size=4, objects="seen")
    for scene in seen:
        assert scene.object_set == "seen"
        assert len(set(scene.colors)) == len(scene.colors) in (2, 3)
        assert not {(o["shape"], o["color"]) for o in scene.objects} & set(HELD_OUT_OBJECTS)
    with pytest.raises(ValueError, match="scene objects must be one of held-out, seen"):
        make_scenes(1, objects="unseen")


def test_input_itself_no_change_all_preserved(scenes, palette):
    for scene in scenes:
        (readback,) = score_goals(scene.image, scene.colors, scene.image[None], palette)
        assert readback.all_present and readback.invented == 0
        assert not readback.changed and readback.max_displacement_m < 0.005


def test_reachable_state_changes_and_keeps_everything(scenes, palette):
    for scene in scenes:
        image, poses = _moved_configuration(scene, stacked=False)
        (readback,) = score_goals(scene.image, scene.colors, image[None], palette)
        assert readback.all_present and readback.invented == 0 and readback.changed and readback.valid_change
        true_move = np.linalg.norm(poses[:, :2] - scene.start_poses[:, :2], axis=1).max()
        assert abs(readback.max_displacement_m - true_move) < 0.012  # read back by colour, against the true pose


def test_stacked_state_counts_the_covered_object(scenes, palette):
    stacks = 0
    for scene in scenes:
        for image, poses in zip(scene.bank, scene.bank_poses):
            if (poses[:, 2] - scene.start_poses[:, 2] > 0.02).any():
                (readback,) = score_goals(scene.image, scene.colors, image[None], palette)
                assert readback.all_present and readback.changed, readback
                stacks += readback.stacked
    assert stacks > 0


def test_stack_rate_counts_goals_that_stack(scenes, palette):
    stacked = [score_scene(s, _moved_configuration(s, stacked=True)[0][None], palette) for s in scenes]
    on_table = [score_scene(s, _moved_configuration(s, stacked=False)[0][None], palette) for s in scenes]
    assert summarize(stacked)["stack_rate"] == 1.0 and summarize(on_table)["stack_rate"] == 0.0
    assert summarize(stacked[:1] + on_table)["stack_rate"] == pytest.approx(1 / (1 + len(on_table)))


def test_real_interaction_is_a_change(scenes, palette):
    readbacks = [score_goals(s.image, s.colors, s.real_goal[None], palette)[0] for s in scenes]
    assert all(r.changed for r in readbacks)


def test_erased_object_is_missing(scenes, palette):
    for scene in scenes:
        erased = _paint(scene.image, palette, scene.colors[0], palette.background[0])
        (readback,) = score_goals(scene.image, scene.colors, erased[None], palette)
        assert readback.present == readback.objects - 1 and readback.invented == 0 and not readback.valid_change


def test_recoloured_object_is_missing_and_invented(scenes, palette):
    for scene in scenes:
        other = next(c for c in palette.names if c not in scene.colors)
        recoloured = _paint(scene.image, palette, scene.colors[0], palette.color_of(other))
        (readback,) = score_goals(scene.image, scene.colors, recoloured[None], palette)
        assert readback.present == readback.objects - 1 and readback.invented == 1


def test_noise_keeps_nothing(scenes, palette):
    noise = np.random.default_rng(0).integers(0, 256, (4, 64, 64, 3), dtype=np.uint8)
    for scene in scenes:
        readbacks = score_goals(scene.image, scene.colors, noise, palette)
        assert all(r.present == 0 and not r.valid_change for r in readbacks)


def test_summary_of_copies_real_goals_and_noise(scenes, palette):
    copies = summarize([score_scene(s, np.repeat(s.image[None], 3, 0), palette) for s in scenes])
    assert copies["objects_present"] == 1.0 and copies["change_rate"] == 0.0 and copies["goals_inventing"] == 0.0
    assert copies["stack_rate"] == 0.0
    assert copies["diversity_rmse"] == 0.0 and copies["plausibility_ratio"] == pytest.approx(1.0)
    real = summarize([score_scene(s, s.real_goal[None], palette) for s in scenes])
    assert real["change_rate"] == 1.0 and real["diversity_rmse"] is None
    noise = np.random.default_rng(1).integers(0, 256, (2, 64, 64, 3), dtype=np.uint8)
    noisy = summarize([score_scene(s, noise, palette) for s in scenes])
    assert noisy["objects_present"] == 0.0 and noisy["plausibility_ratio"] > 3  # far from every reachable state


def test_palette_reads_back_a_render(scenes, palette):
    blobs = find_objects(scenes[0].image, palette)
    assert sorted(b.color for b in blobs) == sorted(scenes[0].colors)
    assert metres_per_pixel(64) == pytest.approx(0.0072, abs=0.0002)
    assert MOVED_METRES / metres_per_pixel(64) > 2  # a 2 cm move is several pixels


def test_segment_labels_each_pixel_by_its_nearest_palette_colour(scenes, palette):
    entries = np.vstack([palette.colors, palette.background])
    noise = np.random.default_rng(0).integers(0, 256, (16, 16, 3), dtype=np.uint8)
    for image in (scenes[0].image, noise):
        expected = np.full(image.shape[:2], -1)
        for row, col in np.ndindex(*image.shape[:2]):
            distances = np.linalg.norm(entries - image[row, col].astype(float), axis=1)
            nearest = int(distances.argmin())
            if nearest < len(palette.names) and distances[nearest] <= COLOR_TOLERANCE:
                expected[row, col] = nearest
        np.testing.assert_array_equal(segment(image, palette), expected)
    assert (segment(scenes[0].image, palette) >= 0).any()
    with pytest.raises(ValueError, match="uint8"):
        segment(scenes[0].image.astype(float), palette)


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp("model") / "policy"
    AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="prior", **TINY)).save_pretrained(folder)
    return folder


def test_seeded_sampling_is_reproducible(scenes, model_dir):
    model = AffordancePolicy.from_pretrained(model_dir)
    first = sample_scene_goals(model, scenes[:2], SamplingOptions(num_samples=3, seed=5))
    again = sample_scene_goals(
        AffordancePolicy.from_pretrained(model_dir), scenes[:2], SamplingOptions(num_samples=3, seed=5)
    )
    other = sample_scene_goals(model, scenes[:2], SamplingOptions(num_samples=3, seed=6))
    assert first.shape == (2, 3, 64, 64, 3) and first.dtype == np.uint8
    assert np.array_equal(first, again) and not np.array_equal(first, other)
    # one scene's goals do not depend on which other scenes are scored with it
    assert np.array_equal(sample_scene_goals(model, scenes[1:2], SamplingOptions(num_samples=3, seed=5))[0], first[1])


def test_metrics_cli_writes_table_per_model(model_dir, tmp_path, capsys):
    out = tmp_path / "metrics"
    args = ["metrics", "--model", f"tiny={model_dir}", "--scenes", "2", "--samples", "2", "--out", str(out)]
    assert cli_main(args) == 0
    report = json.loads((out / "metrics.json").read_text())
    assert set(report["rows"]) == {"tiny", "tiny (reconstruction)", COPY_ROW, PAIRS_ROW}
    assert report["rows"][COPY_ROW]["change_rate"] == 0.0 and report["rows"][PAIRS_ROW]["goals"] == 2
    true_state = report["rows"][PAIRS_ROW]["true_state"]  # the real interactions, from the simulator's poses
    assert true_state["episodes"] == 2 and true_state["moved"] == report["rows"][PAIRS_ROW]["change_rate"] == 1.0
    assert len(report["goals"]["tiny"]) == 4 and report["rows"]["tiny"]["goals"] == 4
    assert "| tiny |" in (out / "metrics.md").read_text()
    assert (out / "goals_tiny.png").exists()
    assert report["meta"]["scene_objects"] == "held-out"
    seen_out = tmp_path / "seen"
    assert (
        cli_main([*args[:3], "--scenes", "1", "--samples", "1", "--scene-objects", "seen", "--out", str(seen_out)]) == 0
    )
    assert json.loads((seen_out / "metrics.json").read_text())["meta"]["scene_objects"] == "seen"
    assert "scenes with seen objects" in (seen_out / "metrics.md").read_text()


def test_metrics_cli_errors(tmp_path, capsys):
    assert cli_main(["metrics", "--model", str(tmp_path / "missing"), "--scenes", "1", "--out", str(tmp_path)]) == 2
    assert "affordhub metrics: error:" in capsys.readouterr().err
    assert cli_main(["metrics", "--model", "a=x", "--model", "a=y", "--scenes", "1", "--out", str(tmp_path)]) == 2
    assert "given twice" in capsys.readouterr().err


def test_goal_quality_goes_into_the_model_card(scenes, model_dir, tmp_path):
    import shutil

    from affordhub.metrics import run_metrics
    from affordhub.metrics.evaluate import record_goal_quality

    folder = tmp_path / "policy"
    shutil.copytree(model_dir, folder)
    rows = run_metrics({"tiny": str(folder)}, scenes[:1], SamplingOptions(num_samples=2))
    policy = AffordancePolicy.from_pretrained(folder)
    record_goal_quality(policy, folder, rows, "affordhub metrics --model x", samples=2)
    card = (folder / "README.md").read_text()
    assert "## Goal quality (held-out simulator scenes)" in card and "`affordhub metrics --model x`" in card
    assert "| tiny |" in card and "| copy the input | 100 % | 0 % | 0 % |" in card
    reloaded = AffordancePolicy.from_pretrained(folder)
    assert reloaded.training_metadata["goal_quality"]["figures"]["tiny"]["goals"] == 2
