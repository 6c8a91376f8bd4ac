"""Goal-directed waypoint chunks (`--waypoint-targets goal`): the object a goal image shows moved is read back from
the two images, and a waypoint chunk pushes it toward where the goal shows it; with no move shown, the uniform
random waypoint of `--waypoint-targets uniform`. With `goal_pick` a goal that shows the object on another one gives
a pick-and-place onto it."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
from test_exploration import models, run_explore, table2_explore_config  # noqa: F401  (models is a fixture)
from test_explore_noise import CHUNK, explore_episode

from affordhub.exploration.buffer import EpisodeRecord
from affordhub.exploration.rollout import GOAL_MODEL_METHODS, GOAL_REDRAWS, METHODS, ExploreConfig, episode_rng
from affordhub.exploration.waypoints import (
    PUSH_BEHIND,
    STACK_RADIUS,
    GoalPush,
    crowds_another_object,
    destination_clearance,
    goal_place_chunk,
    goal_push,
    goal_push_chunk,
    pixel_to_table,
    stack_base,
)
from affordhub.exploration.world import ExplorationWorld, draw_oracle_goal, draw_scene
from affordhub.sim.experts import PUSH_HEIGHT, SAFE_HEIGHT
from affordhub.sim.scene import position_target


@pytest.fixture(scope="module")
def world():
    world = ExplorationWorld(64)
    yield world
    world.close()


def oracle_pair(world, index: int, behaviour: str | None = None):
    """Episode `index`'s scene, first frame, oracle goal and goal image (seed 0), as `rollout.py` draws them."""
    scene = draw_scene(episode_rng(0, index, 0))
    first = world.reset(scene)
    oracle = draw_oracle_goal(episode_rng(0, index, 1), scene)
    return scene, first, oracle, world.render_configuration(oracle.positions, oracle.yaws)


def test_pixels_map_onto_the_table_under_the_overhead_camera():
    np.testing.assert_allclose(pixel_to_table(31.5, 31.5, 64), [0.56, 0.0])
    up, left = pixel_to_table(0, 31.5, 64), pixel_to_table(31.5, 0, 64)
    assert up[0] > 0.56 and abs(up[1]) < 1e-9  # image up is +x
    assert left[1] > 0 and abs(left[0] - 0.56) < 1e-9  # image left is +y
    np.testing.assert_allclose(pixel_to_table(0, 0, 32), pixel_to_table(0, 0, 64) + 0.5 * (
        pixel_to_table(1, 1, 64) - pixel_to_table(0, 0, 64)), atol=1e-9)  # fmt: skip


def test_the_moved_object_is_read_back_from_the_two_images(world):
    """On oracle goals (one object pushed, placed or stacked) the push names that object's colour, its start and its
    goal position within a centimetre of the simulator's."""
    checked = 0
    for index in range(12):
        scene, first, oracle, goal = oracle_pair(world, index)
        push = goal_push(first, goal)
        moved = oracle.object_index
        if sum(o.color == scene.objects[moved].color for o in scene.objects) > 1:
            continue  # two objects of one colour can pair wrongly (documented)
        assert push is not None, (index, oracle.behaviour)
        assert push.color == scene.objects[moved].color
        assert np.linalg.norm(push.start_xy - scene.positions[moved, :2]) < 0.01
        assert np.linalg.norm(push.goal_xy - oracle.positions[moved, :2]) < 0.01
        checked += 1
    assert checked >= 8
    assert goal_push(first, first) is None  # a goal that shows nothing moved gives no push
    table = np.broadcast_to(first[0, 0], first.shape).copy()
    assert goal_push(first, table) is None  # nor one that shows no objects


def test_a_push_chunk_goes_behind_the_object_down_and_along_the_line():
    push = GoalPush("red", np.array([0.5, 0.0]), np.array([0.5, 0.12]))
    rng = np.random.default_rng(0)
    for length in (1, 4, 6):
        chunk = np.stack(goal_push_chunk(rng, push, push.start_xy, length))
        assert len(chunk) == max(length, 4) and (chunk[:, 3] == 1.0).all()  # gripper closed
        targets = position_target(chunk[:, :3])
        assert targets[0, 2] == pytest.approx(SAFE_HEIGHT) and np.allclose(targets[1:, 2], PUSH_HEIGHT)
        np.testing.assert_allclose(targets[0, :2], targets[1, :2])
        assert targets[1, 1] == pytest.approx(-PUSH_BEHIND, abs=0.04)  # behind: the far side from the goal
        assert (np.diff(targets[1:, 1]) > 0).all() and abs(targets[-1, 0] - 0.5) < 0.04  # along the line
        assert 0.03 < targets[-1, 1] < 0.12


def test_a_stacking_goal_is_read_and_its_chunk_picks_the_object_and_puts_it_on_the_other(world, models):  # noqa: F811
    stacks = []
    for index in range(16):
        scene, first, oracle, goal = oracle_pair(world, index)
        push = goal_push(first, goal)
        if push is None or len({o.color for o in scene.objects}) < len(scene.objects):
            continue
        base = stack_base(first, push)
        if oracle.behaviour == "stack":
            assert base is not None and np.linalg.norm(base - scene.positions[oracle.other_index, :2]) < 0.015
            stacks.append(index)
        else:
            assert base is None, (index, oracle.behaviour)  # a goal on the table is pushed, as with `goal`
    assert len(stacks) >= 3

    chunk = np.stack(goal_place_chunk(np.array([0.5, 0.0]), np.array([0.6, 0.1])))
    assert chunk[:, 3].tolist() == [-1, -1, 1, 1, 1, 1, -1, -1]  # open, grasp, carry, release
    targets = position_target(chunk[:, :3])
    np.testing.assert_allclose(targets[:4, :2], [[0.5, 0.0]] * 4, atol=1e-9)
    np.testing.assert_allclose(targets[4:, :2], [[0.6, 0.1]] * 4, atol=1e-9)
    assert targets[1, 2] < 0.03 and targets[5, 2] > targets[1, 2] + 0.035  # grasps low, puts down a cube higher

    stacked = 0
    for index in stacks[:3]:
        _, episode, _ = explore_episode(
            models, index=index, random_waypoint_prob=1.0, waypoint_targets="goal_pick", episode_steps=8
        )
        assert episode.metadata["goal_place_chunks"] == 1 and episode.metadata["goal_stack_base"] is not None
        assert episode.metadata["chunk_starts"] == [
            [0, "goal_place"],
            [CHUNK, "goal_place"],
        ]  # 8 actions: two whole chunks of 3
        goal = np.asarray(episode.metadata["oracle_goal_positions"])
        moved = int(np.argmax(np.linalg.norm(goal - episode.object_positions[0], axis=1)))
        stacked += bool(np.linalg.norm(episode.object_positions[-1, moved] - goal[moved]) < 0.02)
    assert stacked >= 2


def test_goal_chunks_push_the_object_the_oracle_goal_moved(models):  # noqa: F811
    """Every chunk a waypoint chunk: with goal targets the oracle's object ends nearer its goal position than with
    uniform ones, and the episode records the push; with no goal the two are the same episode."""
    nearer = {}
    for targets in ("uniform", "goal"):
        distances = []
        for index in range(6):
            _, episode, _ = explore_episode(
                models, noise_std=0.5, random_waypoint_prob=1.0, waypoint_targets=targets, index=index
            )
            goal = np.asarray(episode.metadata["oracle_goal_positions"])
            moved = int(np.argmax(np.linalg.norm(goal[:, :2] - episode.object_positions[0, :, :2], axis=1)))
            start, end = episode.object_positions[0, moved, :2], episode.object_positions[-1, moved, :2]
            distances.append(np.linalg.norm(end - goal[moved, :2]) / np.linalg.norm(start - goal[moved, :2]))
            assert episode.metadata["waypoint_targets"] == targets
            pushes = episode.metadata["goal_push_chunks"]
            sources = [source for _, source in episode.metadata["chunk_starts"]]
            assert sources.count("goal_push") == pushes and sources.count("waypoint") == len(sources) - pushes
            assert (pushes > 0) == (targets == "goal" and episode.metadata["goal_push"] is not None)
        nearer[targets] = np.array(distances)
    assert np.mean(nearer["goal"]) < np.mean(nearer["uniform"]) - 0.2
    assert (nearer["goal"] < 0.9).sum() >= 3

    _, uniform, _ = explore_episode(models, method="none", random_waypoint_prob=1.0, waypoint_targets="uniform")
    _, goal, _ = explore_episode(models, method="none", random_waypoint_prob=1.0, waypoint_targets="goal")
    np.testing.assert_array_equal(uniform.actions, goal.actions)
    assert goal.metadata["goal_push"] is None and goal.metadata["random_waypoint_chunks"] > 0


def test_waypoint_targets_are_checked_recorded_and_a_resume_must_match(models, tmp_path, capsys):  # noqa: F811
    with pytest.raises(ValueError, match="waypoint_targets must be one of uniform, goal"):
        ExploreConfig(method="none", encoder="x", waypoint_targets="anywhere")
    options = ["--no-dataset", "--head", "keypoint_state", "--action-chunk", "2", "--random-waypoint-prob", "0.5"]
    run = tmp_path / "run"
    assert run_explore(run, "oracle", models, *options, "--waypoint-targets", "goal") == 0
    assert json.loads((run / "run.json").read_text())["waypoint_targets"] == "goal"
    assert "a push\n  of the object the goal image shows moved" in (run / "policy" / "README.md").read_text()
    metadata = json.loads((run / "policy" / "training_metadata.json").read_text())["exploration"]
    assert metadata["waypoint_targets"] == "goal"
    assert run_explore(run, "oracle", models, *options, "--resume") == 2
    assert "different waypoint_targets" in capsys.readouterr().err

    old = tmp_path / "old"  # a run from before the option had uniform waypoints
    assert run_explore(old, "none", models, *options) == 0
    run_json = old / "run.json"
    run_json.write_text(
        json.dumps({k: v for k, v in json.loads(run_json.read_text()).items() if k != "waypoint_targets"})
    )
    assert run_explore(old, "none", models, *options, "--resume") == 0


def test_a_goal_that_puts_its_object_beside_another_crowds_it_one_on_it_or_clear_of_it_does_not(world):
    scene = draw_scene(episode_rng(0, 0, 0))
    first = world.reset(scene)
    colors = [o.color for o in scene.objects]
    red, blue, extra = colors.index("red"), colors.index("blue"), 2  # the two evaluation cubes, then the extra
    away = scene.positions[blue, :2] - scene.positions[extra, :2]
    away /= np.linalg.norm(away)  # beside the blue cube on the side away from the extra object

    def red_at(xy, lift=0.0):
        positions = scene.positions.copy()
        positions[red, :2] = xy
        positions[red, 2] += lift
        return world.render_configuration(positions, scene.yaws)

    beside = red_at(scene.positions[blue, :2] + 0.05 * away)
    on_top = red_at(scene.positions[blue, :2], lift=0.04)
    clear = red_at(scene.positions[blue, :2] + 0.12 * away)
    assert abs(destination_clearance(first, goal_push(first, beside)) - 0.05) < 0.01
    assert destination_clearance(first, goal_push(first, on_top)) < STACK_RADIUS
    assert crowds_another_object(first, beside, 0.07)
    assert not crowds_another_object(first, beside, 0.04)  # 5 cm is clear of a 4 cm clearance
    assert not crowds_another_object(first, on_top, 0.07)  # a stacking goal
    assert not crowds_another_object(first, clear, 0.07)
    assert not crowds_another_object(first, first, 0.07)  # no readable move


class FlatGoals:
    """A goal sampler whose every goal is a flat grey image of one random byte drawn from its row's generator."""

    image_size = 32

    def sample_goals(self, images, num_samples=1, temperature=1.0, generator=None):
        values = torch.stack([torch.randint(0, 256, (), generator=g) for g in generator]).float() / 255
        return values[:, None, None, None, None].expand(len(values), 1, 3, *images.shape[-2:])


def test_crowding_goals_are_drawn_again_from_their_episodes_streams(models, monkeypatch):  # noqa: F811
    """With `goal_clearance` a round's goals that crowd another object are drawn again, each from its episode's own
    generator, until one does not or `GOAL_REDRAWS` further draws are spent (the last is kept); the others keep
    their first draw, which is the goal the run without the option samples."""
    from affordhub.exploration import rollout

    monkeypatch.setattr(rollout, "crowds_another_object", lambda first, goal, clearance: goal[0, 0, 0] < 128)
    ours = str(models / "ours")
    config = ExploreConfig(
        method="ours", encoder=ours, goal_model=ours, episodes=12, episodes_per_round=12, image_size=32
    )
    goals = {}
    for clearance in (0.0, 0.07):
        context = rollout.RolloutContext(dataclasses.replace(config, goal_clearance=clearance))
        context.sampler = FlatGoals()
        goals[clearance] = context.round_goals(0)
        context.close()
    redrawn = 0
    for i in range(12):
        generator = rollout.goal_generator(0, i)
        values = [int(torch.randint(0, 256, (), generator=generator)) for _ in range(1 + rollout.GOAL_REDRAWS)]
        draws = next((k + 1 for k, v in enumerate(values) if v >= 128), len(values))
        assert goals[0.0][i].draws == 1 and goals[0.0][i].image[0, 0, 0] == values[0]
        assert goals[0.07][i].draws == draws and goals[0.07][i].image[0, 0, 0] == values[draws - 1]
        redrawn += draws > 1
    assert 0 < redrawn < 12


def test_goal_clearance_is_checked_recorded_and_a_resume_must_match(models, tmp_path, capsys):  # noqa: F811
    for method, clearance, message in [
        ("ours", 0.02, "goal_clearance must be 0 .off. or a finite number > 0.025"),
        ("ours", float("nan"), "goal_clearance must be 0"),
        ("oracle", 0.07, "method oracle samples none"),
    ]:
        with pytest.raises(ValueError, match=message):
            ExploreConfig(method=method, encoder="x", goal_model="x", goal_clearance=clearance)
    run = tmp_path / "run"
    assert run_explore(run, f"ours:{models / 'ours'}", models, "--no-dataset", "--goal-clearance", "0.07") == 0
    assert json.loads((run / "run.json").read_text())["goal_clearance"] == 0.07
    assert "less than 0.07 m beside another object is drawn again" in (run / "policy" / "README.md").read_text()
    for path in sorted((run / "episodes").glob("*.npz")):
        sampler = EpisodeRecord.load(path).metadata["goal_sampler"]
        assert sampler["goal_clearance"] == 0.07 and 1 <= sampler["draws"] <= 1 + GOAL_REDRAWS
    assert run_explore(run, f"ours:{models / 'ours'}", models, "--no-dataset", "--resume") == 2
    assert "different goal_clearance" in capsys.readouterr().err


def test_table2_redraws_every_goal_models_goals_and_no_other_methods(models, tmp_path, monkeypatch):  # noqa: F811
    """`experiment table2 --goal-clearance` reaches ours, the CVAE and Pix2Pix alike and no method that samples no
    goals; it is recorded, a resume must match it (a run from before the option ran without it), and a value
    explore refuses, or a table with no goal-model row, is refused before anything is written."""
    import affordhub.experiments.table2.stages as stages
    from affordhub.experiments.table2 import BUDGETS, ExperimentError, Table2Options, explore_config, run_table2
    from affordhub.experiments.table2.report import goal_clearance_description
    from affordhub.exploration.options import LearnerOptions

    # the toy models take 32x32 images, not the evaluation scenes' 64x64 of the goal grids (not under test here)
    monkeypatch.setattr(stages, "stage_goal_grids", lambda *args: {"grids": {}, "methods_in_all": []})
    out = tmp_path / "t2"
    config = table2_explore_config(out, models, monkeypatch, "--goal-clearance", "0.07", methods="ours")
    assert (config.method, config.goal_clearance) == ("ours", 0.07)
    state_file = out / "table2_state.json"
    assert json.loads(state_file.read_text())["stages"]["settings"]["goal_clearance"] == 0.07
    goal_models = {"ours": "a", "cvae": "b", "pix2pix": "c"}
    for method in METHODS:
        clearance = explore_config(method, 1, "enc", goal_models, BUDGETS["toy"], LearnerOptions(goal_clearance=0.07))
        assert clearance.goal_clearance == (0.07 if method in GOAL_MODEL_METHODS else 0.0), method
    assert "less than 0.07 m beside another object are drawn again" in goal_clearance_description(0.07)
    assert goal_clearance_description(0.0) == ""

    older = tmp_path / "older"
    table2_explore_config(older, models, monkeypatch, methods="ours")
    state = json.loads((older / "table2_state.json").read_text())
    del state["stages"]["settings"]["goal_clearance"]
    (older / "table2_state.json").write_text(json.dumps(state))
    assert table2_explore_config(older, models, monkeypatch, "--resume", methods="ours").goal_clearance == 0.0
    with pytest.raises(ExperimentError, match="was started with other settings"):
        options = Table2Options(budget="toy", model=str(models / "ours"), methods="ours", resume=True)
        run_table2(older, options, LearnerOptions(goal_clearance=0.07))

    with pytest.raises(ValueError, match="goal_clearance must be 0 .off. or a finite number > 0.025"):
        LearnerOptions(goal_clearance=0.02)
    with pytest.raises(ExperimentError, match="none of the methods oracle, none samples any"):
        run_table2(
            tmp_path / "bad", Table2Options(budget="toy", methods="oracle,none"), LearnerOptions(goal_clearance=0.07)
        )
    assert not (tmp_path / "bad").exists()
