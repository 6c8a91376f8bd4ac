"""Exploration noise options: per-step or per-chunk Gaussian noise, random waypoints over the objects (epsilon-greedy
on chunks), recorded and checked on resume, the same for every row of `experiment table2`."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from test_exploration import TOY, models, run_explore, table2_explore_config  # noqa: F401  (models: a fixture)

from affordhub.exploration.rollout import ExploreConfig, RolloutContext, episode_rng
from affordhub.exploration.waypoints import (
    RANDOM_WAYPOINT_HEIGHT,
    RANDOM_WAYPOINT_MARGIN,
    random_waypoint,
    random_waypoint_chunk,
)
from affordhub.sim.scene import OBJECT_AREA_HIGH, OBJECT_AREA_LOW, position_target

CHUNK = 3


def explore_episode(models, method="oracle", index=0, **options):  # noqa: F811
    """Episode `index` of a tiny keypoint_state run planning CHUNK actions, and the plan its policy made at each step."""
    config = ExploreConfig(
        method=method, encoder=str(models / "ours"), head="keypoint_state", action_chunk=CHUNK,
        **{"episode_steps": 6, "image_size": 32, **options},
    )  # fmt: skip
    context = RolloutContext(config)
    try:
        episode = context.run(index)
    finally:
        context.close()
    policy = context.policy
    goal = torch.from_numpy(episode.goal_image[None]).permute(0, 3, 1, 2).float() / 255
    plans = []
    for step in range(0, len(episode.actions), CHUNK):
        image = torch.from_numpy(episode.frames[step][None]).permute(0, 3, 1, 2).float() / 255
        state = torch.from_numpy(episode.states[step][None])
        with torch.no_grad():
            plans.append(policy._action_chunk(policy.encode(image), policy.encode(goal), image, goal, state)[0])
    return config, episode, torch.cat(plans).numpy()[: len(episode.actions)]


def test_random_waypoints_lie_low_over_the_objects_with_the_gripper_open_or_closed():
    rng = np.random.default_rng(0)
    actions = np.stack([random_waypoint(rng) for _ in range(2000)])
    targets = position_target(actions[:, :3])
    low = [*(OBJECT_AREA_LOW - RANDOM_WAYPOINT_MARGIN), RANDOM_WAYPOINT_HEIGHT[0]]
    high = [*(OBJECT_AREA_HIGH + RANDOM_WAYPOINT_MARGIN), RANDOM_WAYPOINT_HEIGHT[1]]
    assert (targets >= np.array(low) - 1e-9).all() and (targets <= np.array(high) + 1e-9).all()
    assert targets[:, 2].max() > 0.09 and targets[:, 2].min() < 0.02  # the whole height range, no higher
    assert set(actions[:, 3]) == {-1.0, 1.0}


def test_a_random_chunk_holds_its_target_and_can_grasp_or_release():
    rng = np.random.default_rng(1)
    chunks = [np.stack(random_waypoint_chunk(rng, 4)) for _ in range(200)]
    assert all((c[:, :3] == c[0, :3]).all() and c[0, 3] == c[1, 3] and c[2, 3] == c[3, 3] for c in chunks)
    patterns = {(c[0, 3], c[2, 3]) for c in chunks}
    assert patterns == {(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)}  # open, grasp, release, closed
    assert len(random_waypoint_chunk(rng, 1)) == 1


def test_step_noise_is_todays_draw_per_action(models):  # noqa: F811
    """The default reproduces the runs made before the options: one N(0, std^2) draw per action from stream 2."""
    config, episode, plans = explore_episode(models, noise_std=0.3)
    noise = episode_rng(config.seed, 0, 2)
    expected = np.clip(plans + np.stack([noise.normal(0.0, 0.3, 4) for _ in plans]), -1, 1)
    np.testing.assert_allclose(episode.actions, expected, atol=1e-5)
    assert episode.metadata["noise_mode"] == "step" and episode.metadata["random_waypoint_chunks"] == 0
    assert episode.metadata["chunk_starts"] == [[t, "policy"] for t in range(0, len(episode.actions), CHUNK)]


def test_chunk_noise_displaces_a_whole_chunk_by_one_draw(models):  # noqa: F811
    def offsets(mode):
        _, episode, plans = explore_episode(models, noise_std=0.2, noise_mode=mode)
        offset = (episode.actions - plans).reshape(-1, CHUNK, 4)
        inside = (np.abs(episode.actions) < 0.999).reshape(-1, CHUNK, 4).all(1)  # components never clipped
        return offset, inside

    offset, inside = offsets("chunk")
    spread = np.abs(offset - offset[:, :1]).max(1)  # (chunks, 4): how much the offset changes within a chunk
    assert inside.sum() >= 2 and spread[inside].max() < 1e-5
    assert np.abs(offset[:, 0]).max() > 0.05  # noise there is
    offset, inside = offsets("step")
    spread = np.abs(offset - offset[:, :1]).max(1)
    assert spread[inside].max() > 0.05


def test_every_chunk_can_become_one_random_waypoint(models):  # noqa: F811
    _, episode, _ = explore_episode(models, noise_std=0.5, random_waypoint_prob=1.0)
    chunks = episode.actions.reshape(-1, CHUNK, 4)
    assert (chunks[..., :3] == chunks[:, :1, :3]).all()  # one target per chunk, no noise added
    assert (chunks[:, 1:, 3] == chunks[:, 1:2, 3]).all()  # the gripper drawn again for the second half
    assert len({tuple(c[0]) for c in chunks}) == len(chunks)
    targets = position_target(chunks[:, 0, :3])
    assert (targets[:, 2] <= RANDOM_WAYPOINT_HEIGHT[1] + 1e-6).all() and set(chunks[:, 0, 3]) <= {-1.0, 1.0}
    assert episode.metadata["random_waypoint_chunks"] == len(chunks)
    assert episode.metadata["chunk_starts"] == [[t, "waypoint"] for t in range(0, len(episode.actions), CHUNK)]
    assert episode.metadata["random_waypoint_prob"] == 1.0


def test_noise_options_are_checked():
    with pytest.raises(ValueError, match="noise_mode must be one of step, chunk"):
        ExploreConfig(method="none", encoder="x", noise_mode="burst")
    with pytest.raises(ValueError, match=r"random_waypoint_prob must be in \[0, 1\]"):
        ExploreConfig(method="none", encoder="x", random_waypoint_prob=1.5)
    for field, value in (("noise_std", float("nan")), ("noise_std", float("inf")), ("temperature", -1.0)):
        with pytest.raises(ValueError, match=f"{field} must be a finite number >= 0"):
            ExploreConfig(method="none", encoder="x", **{field: value})
    for value in (0.0, float("nan")):
        with pytest.raises(ValueError, match="lr must be a finite number > 0"):
            ExploreConfig(method="none", encoder="x", lr=value)


def test_noise_options_are_recorded_and_a_resume_must_match(models, tmp_path, capsys):  # noqa: F811
    options = ["--no-dataset", "--head", "keypoint_state", "--action-chunk", "2"]
    noise = ["--noise-mode", "chunk", "--random-waypoint-prob", "0.25"]
    run = tmp_path / "run"
    assert run_explore(run, "none", models, *options, *noise) == 0
    saved = json.loads((run / "run.json").read_text())
    assert saved["noise_mode"] == "chunk" and saved["random_waypoint_prob"] == 0.25
    card = (run / "policy" / "README.md").read_text()
    assert "drawn\n  per planned chunk" in card and "with probability 0.25 a planned chunk replaced" in card
    assert "planning 2 actions at once" in card
    metadata = json.loads((run / "policy" / "training_metadata.json").read_text())["exploration"]
    assert metadata["noise_mode"] == "chunk" and metadata["random_waypoint_prob"] == 0.25
    assert run_explore(run, "none", models, *options, "--resume") == 2
    assert "different noise_mode, random_waypoint_prob" in capsys.readouterr().err
    assert run_explore(run, "none", models, *options, *noise, "--resume") == 0

    old = tmp_path / "old"  # a run from before the options had per-step noise and no random waypoints
    assert run_explore(old, "none", models, "--no-dataset") == 0
    run_json = old / "run.json"
    keep = {
        k: v for k, v in json.loads(run_json.read_text()).items() if k not in ("noise_mode", "random_waypoint_prob")
    }
    run_json.write_text(json.dumps(keep))
    assert run_explore(old, "none", models, "--no-dataset", "--resume") == 0
    assert "per action" in (old / "policy" / "README.md").read_text()


def test_table2_gives_every_method_the_same_head_chunk_and_noise(models, tmp_path, monkeypatch):  # noqa: F811
    """`experiment table2 --action-chunk / --noise-*` reach each method's ExploreConfig and the recorded settings."""
    out = tmp_path / "t2"
    options = ["--head", "keypoint_state", "--action-chunk", "4", "--noise-std", "0.3", "--noise-mode", "chunk"]
    config = table2_explore_config(out, models, monkeypatch, *options, "--random-waypoint-prob", "0.5")
    assert (config.method, config.head, config.action_chunk) == ("none", "keypoint_state", 4)
    assert (config.noise_std, config.noise_mode, config.random_waypoint_prob) == (0.3, "chunk", 0.5)
    settings = json.loads((out / "table2_state.json").read_text())["stages"]["settings"]
    assert settings["noise_mode"] == "chunk" and settings["action_chunk"] == 4

    from affordhub.experiments.table2 import ExperimentError, Table2Options, run_table2

    with pytest.raises(ExperimentError, match="other settings"):  # a resume with other noise
        run_table2(out, Table2Options(budget="toy", model=str(models / "ours"), methods="none", resume=True))
