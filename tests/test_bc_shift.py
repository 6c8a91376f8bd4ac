"""Shift augmentation of relabelled BC (`--bc-shift`): images, targets and state translated together, consistently
with what the simulator shows when the objects really move on the table; checked, recorded and the same for every
row of `table2`."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from test_exploration import TINY, models, run_explore, state_episode, table2_explore_config  # noqa: F401

from affordhub.cli import main as cli_main
from affordhub.exploration.augment import shift_images, shift_scene, table_shift
from affordhub.exploration.learner import BehaviourCloning
from affordhub.exploration.rollout import ExploreConfig, episode_rng
from affordhub.exploration.world import ExplorationWorld, draw_scene
from affordhub.metrics.segmentation import find_objects, rendered_palette
from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy
from affordhub.sim.scene import POSITION_BOX_HIGH, POSITION_BOX_LOW


def test_an_image_shift_moves_every_pixel_and_repeats_the_border():
    images = torch.zeros(2, 3, 8, 8, dtype=torch.uint8)
    images[:, :, 3, 4] = 200
    images[:, 1, :, 0] = 7  # a left border column
    shifted = shift_images(images, torch.tensor([2, -3]), torch.tensor([1, 0]))
    assert shifted.dtype == torch.uint8 and shifted.shape == images.shape
    assert shifted[0, :, 5, 5].tolist() == [200] * 3 and int(shifted[0].sum()) == 3 * 200 + 8 * 7 + 8 * 7
    assert shifted[1, :, 0, 4].tolist() == [200] * 3  # moved up by 3
    assert shifted[0, 1, :, :2].eq(7).all()  # the column moved right by one; the uncovered one repeats the border
    assert torch.equal(shift_images(images, torch.zeros(2, dtype=torch.long), torch.zeros(2, dtype=torch.long)), images)


def test_a_shifted_image_is_what_the_camera_shows_of_the_translated_scene():
    """The objects moved on the table by `table_shift(rows, cols)` render where the shifted image shows them."""
    world = ExplorationWorld(64)
    try:
        scene = draw_scene(episode_rng(0, 3, 0))
        first = world.reset(scene)
        rows, cols = torch.tensor([3]), torch.tensor([-4])
        dx, dy = table_shift(rows, cols, 64)[0].numpy()
        moved = scene.positions.copy()
        moved[:, 0] += dx
        moved[:, 1] += dy
        rendered = world.render_configuration(moved, scene.yaws)
    finally:
        world.close()
    shifted = shift_images(torch.from_numpy(first).permute(2, 0, 1)[None], rows, cols)[0].permute(1, 2, 0).numpy()
    palette = rendered_palette(64)
    expected = {b.color: np.array(b.centroid) for b in find_objects(rendered, palette)}
    found = {b.color: np.array(b.centroid) for b in find_objects(shifted, palette)}
    assert expected and set(found) == set(expected)
    before = {b.color: np.array(b.centroid) for b in find_objects(first, palette)}
    for color, centroid in expected.items():
        assert np.abs(found[color] - centroid).max() < 0.6, color  # within a pixel of where the simulator shows it
        assert np.abs(before[color] - centroid).max() > 2.5  # and the objects did move


def test_a_shifted_batch_moves_targets_and_state_by_the_same_table_distance():
    generator = torch.Generator().manual_seed(0)
    current = torch.randint(0, 255, (16, 3, 64, 64), dtype=torch.uint8)
    goal = torch.randint(0, 255, (16, 3, 64, 64), dtype=torch.uint8)
    state = torch.tensor([[0.5, 0.05, 0.1, 0.04]]).repeat(16, 1)
    target = torch.rand(16, 4, 4) * 2 - 1
    out_current, out_goal, out_state, out_target = shift_scene(current, goal, state, target, 3, generator)
    metres = out_state[:, :2] - state[:, :2]
    box = torch.as_tensor(POSITION_BOX_HIGH[:2] - POSITION_BOX_LOW[:2], dtype=torch.float32)
    torch.testing.assert_close(out_target[..., :2] - target[..., :2], (2 * metres / box)[:, None].expand(16, 4, 2))
    assert torch.equal(out_target[..., 2:], target[..., 2:]) and torch.equal(out_state[:, 2:], state[:, 2:])
    steps = metres / table_shift(torch.ones(1), torch.ones(1), 64)[0]  # (rows, cols): whole pixels, at most 3
    torch.testing.assert_close(steps, steps.round())
    assert steps.abs().max() <= 3 and len(set(map(tuple, steps.round().tolist()))) > 4
    for b in range(16):  # o_t and o_g moved by the same shift
        rows, cols = steps[b].round().long()
        expected = shift_images(torch.stack([current[b], goal[b]]), rows.repeat(2), cols.repeat(2))
        assert torch.equal(out_current[b], expected[0]) and torch.equal(out_goal[b], expected[1])


def test_bc_with_shifts_learns_and_is_a_pure_function_of_the_seed():
    """On the keypoint_state head's toy buffer (actions that need the state and the goal image) BC on shifted
    batches still learns, and two runs from the same seeds give the same losses."""
    from affordhub.exploration.learner import use_action_head

    losses = []
    for _ in range(2):
        torch.manual_seed(0)
        policy = AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="action", **TINY))
        use_action_head(policy, "keypoint_state")
        bc = BehaviourCloning(policy, lr=3e-3, batch_size=32, relabel="final", shift_px=2)
        rng = np.random.default_rng(2)
        for index in range(24):
            bc.add(state_episode(index, 6, rng))
        generator = torch.Generator().manual_seed(0)
        first = bc.update(5, generator)
        bc.update(200, generator)
        losses.append((first, bc.update(5, generator)))
    assert losses[0] == losses[1] and losses[0][1] < 0.2 * losses[0][0]
    with pytest.raises(ValueError, match="needs a pixel head"):
        BehaviourCloning(AffordancePolicy(AffordanceConfig(**TINY)), 1e-3, 32, "final", shift_px=2)


def test_bc_shift_is_checked_recorded_and_a_resume_must_match(models, tmp_path, capsys):  # noqa: F811
    with pytest.raises(ValueError, match=r"bc_shift must be in 0 \.\. 16 px"):
        ExploreConfig(method="none", encoder="x", head="keypoint", bc_shift=17)
    with pytest.raises(ValueError, match="bc_shift needs a pixel head"):
        ExploreConfig(method="none", encoder="x", bc_shift=2)
    options = ["--no-dataset", "--head", "keypoint_state", "--action-chunk", "2", "--random-waypoint-prob", "0.5"]
    run = tmp_path / "run"
    assert run_explore(run, "none", models, *options, "--bc-shift", "2") == 0
    assert json.loads((run / "run.json").read_text())["bc_shift"] == 2
    assert json.loads((run / "policy" / "training_metadata.json").read_text())["exploration"]["bc_shift"] == 2
    assert "shifted on the table by up to 2 px" in (run / "policy" / "README.md").read_text().replace("\n  ", " ")
    assert run_explore(run, "none", models, *options, "--resume") == 2
    assert "different bc_shift" in capsys.readouterr().err

    old = tmp_path / "old"  # a run from before the option: no shifts
    assert run_explore(old, "none", models, *options) == 0
    run_json = old / "run.json"
    run_json.write_text(json.dumps({k: v for k, v in json.loads(run_json.read_text()).items() if k != "bc_shift"}))
    assert run_explore(old, "none", models, *options, "--resume") == 0
    assert "shifted on the table" not in (old / "policy" / "README.md").read_text().replace("\n  ", " ")


def test_table2_gives_every_method_the_same_shift(models, tmp_path, monkeypatch, capsys):  # noqa: F811
    out = tmp_path / "t2"
    config = table2_explore_config(out, models, monkeypatch, "--head", "keypoint", "--bc-shift", "3")
    assert config.bc_shift == 3
    assert json.loads((out / "table2_state.json").read_text())["stages"]["settings"]["bc_shift"] == 3
    code = cli_main(
        [
            "experiment",
            "table2",
            "--out",
            str(tmp_path / "bad"),
            "--budget",
            "toy",
            "--learner",
            "paper",
            "--bc-shift",
            "2",
        ]
    )
    assert code != 0 and "bc_shift needs a pixel head" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
