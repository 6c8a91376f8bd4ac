"""Simulated passive data: deterministic episodes, held-out eval objects, LeRobot output and frame pairs."""

import json

import numpy as np
import pytest

from affordhub.sim.simdata import eval_object_pairs, object_pool, simulate_episode
from dataset_builders.sim import generate


@pytest.fixture(scope="module")
def simdata_root(tmp_path_factory):
    out = tmp_path_factory.mktemp("simdata") / "sim"
    report = generate(out, episodes=4, seed=7, exclude_eval_objects=True, workers=1, progress=False)
    assert report.episodes_written == 4 and not report.skipped
    return out


def test_episode_is_deterministic_and_well_formed():
    first, second = simulate_episode(3, 5), simulate_episode(3, 5)
    np.testing.assert_array_equal(first.frames, second.frames)
    np.testing.assert_array_equal(first.action, second.action)
    assert first.metadata == second.metadata
    T = len(first.frames)
    assert 10 <= T <= 100
    assert first.frames.shape == (T, 64, 64, 3) and first.frames.dtype == np.uint8
    assert first.state.shape == (T, 4) and first.action.shape == (T, 4)
    assert np.all(np.abs(first.action) <= 1.0)
    assert first.metadata["behaviour"] in ("push", "pick_place", "stack")
    assert first.metadata["seed"] == 3 and first.metadata["episode_index"] == 5
    retreat_from = first.metadata["retreat_from_frame"]
    assert 5 <= retreat_from <= T - 4  # the retreat frames follow the expert's and are marked
    np.testing.assert_allclose(first.state[-1, :3], [0.36, 0.0, 0.20], atol=0.003)  # the arm out of view
    assert set(first.metadata["interaction"]) >= {"moved", "lifted", "stacked", "final_displacement"}
    other = simulate_episode(3, 6)
    assert other.metadata["objects"] != first.metadata["objects"] or not np.array_equal(
        other.frames[0], first.frames[0]
    )


def test_scripted_interactions_mostly_succeed_and_move_objects():
    episodes = [simulate_episode(0, i) for i in range(9)]
    assert np.mean([e.metadata["success"] for e in episodes]) >= 0.8
    assert {e.metadata["behaviour"] for e in episodes} == {"push", "pick_place", "stack"}
    for episode in episodes:
        assert np.abs(episode.frames[-1].astype(int) - episode.frames[0].astype(int)).sum() > 500
        if episode.metadata["success"]:
            assert episode.metadata["interaction"]["moved"]
            assert episode.metadata["interaction"]["stacked"] == (episode.metadata["behaviour"] == "stack")


def test_object_pool_selection_and_eval_exclusion():
    assert eval_object_pairs() == {("cube", "red"), ("cube", "blue")}
    pool = object_pool(exclude_eval_objects=True)
    assert ("cube", "red") not in pool and ("cylinder", "red") in pool
    assert ("cube", "red") in object_pool(exclude_eval_objects=False)
    assert set(object_pool(["cylinder"], exclude_eval_objects=True)) == {
        ("cylinder", c) for _, c in object_pool(["cylinder"])
    }
    assert object_pool(["green_bar", "yellow"], exclude_eval_objects=False) == sorted(
        {("bar", "green"), ("cube", "yellow"), ("cylinder", "yellow"), ("bar", "yellow")},
        key=object_pool(exclude_eval_objects=False).index,
    )
    with pytest.raises(ValueError, match="--objects entry"):
        object_pool(["sphere"])
    with pytest.raises(ValueError, match="at least 2"):
        object_pool(["red_cube", "blue_cube"], exclude_eval_objects=True)


def test_output_loads_with_lerobot_and_excludes_eval_objects(simdata_root):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/sim", root=simdata_root, video_backend="pyav")
    assert dataset.meta.total_episodes == 4 and dataset.fps == 10
    features = dataset.meta.features
    assert features["observation.image"]["shape"] == (64, 64, 3)
    assert features["observation.state"]["names"] == ["ee_x", "ee_y", "ee_z", "gripper_opening"]
    assert features["action"]["shape"] == (4,)
    item = dataset[0]
    assert tuple(item["observation.image"].shape) == (3, 64, 64)
    assert item["task"].split()[0] in ("push", "pick", "stack")
    lines = [json.loads(line) for line in (simdata_root / "meta" / "provenance.jsonl").read_text().splitlines()]
    assert len(lines) == 4
    for record in lines:
        for obj in record["objects"]:
            assert (obj["shape"], obj["color"]) not in eval_object_pairs()


def test_output_feeds_the_frame_pair_dataset(simdata_root):
    from affordhub.data.pairs import FramePairDataset, PairGap

    pairs = FramePairDataset([simdata_root], gap=PairGap.last())
    assert len(pairs) > 40
    item = pairs[0]
    assert tuple(item["observation.image"].shape) == (3, 64, 64)
    assert tuple(item["observation.goal_image"].shape) == (3, 64, 64)
    assert float((item["observation.image"] - item["observation.goal_image"]).abs().sum()) > 1.0


def test_cli_rejects_bad_arguments(tmp_path, capsys):
    from affordhub.cli import main

    with pytest.raises(SystemExit) as exit_:  # an out-of-bounds number is refused while parsing
        main(["simdata", str(tmp_path / "a"), "--episodes", "0"])
    assert exit_.value.code == 2 and "--episodes" in capsys.readouterr().err
    assert main(["simdata", str(tmp_path / "b"), "--episodes", "2", "--objects", "sphere"]) == 2
    assert "sphere" in capsys.readouterr().err
    assert main(["simdata", str(tmp_path / "c"), "--episodes", "2", "--behaviours", "juggle"]) == 2


def test_cli_writes_and_resumes(tmp_path, capsys):
    from affordhub.cli import main

    out = tmp_path / "sim"
    assert main(["simdata", str(out), "--episodes", "2", "--seed", "1", "--no-progress", "--image-format", "png"]) == 0
    printed = capsys.readouterr().out
    assert "2 episodes" in printed and "interaction over 2 episodes (true simulator state): moved" in printed
    assert (
        main(
            [
                "simdata",
                str(out),
                "--episodes",
                "2",
                "--seed",
                "1",
                "--no-progress",
                "--image-format",
                "png",
                "--resume",
            ]
        )
        == 0
    )
    assert main(["simdata", str(out), "--episodes", "2", "--no-progress"]) == 2  # OUT exists, no --resume


def test_restyled_simulation_equals_a_fresh_one():
    from affordhub.sim.scene import ObjectSpec, TableTopSim

    wanted = [
        ObjectSpec("cube", "green", 0.0213),
        ObjectSpec("cylinder", "yellow", 0.0178),
        ObjectSpec("bar", "purple", 0.019),
    ]
    fresh = TableTopSim(wanted, max_render_size=(64, 64))
    reused = TableTopSim(
        [ObjectSpec("cube", "red"), ObjectSpec("cylinder", "red", 0.025), ObjectSpec("bar", "red", 0.012)],
        max_render_size=(64, 64),
    )
    try:
        reused.restyle(wanted)
        for name in (
            "geom_size",
            "geom_rbound",
            "geom_aabb",
            "bvh_aabb",
            "body_inertia",
            "body_invweight0",
            "dof_invweight0",
            "body_subtreemass",
            "geom_rgba",
            "qpos0",
            "stat",
        ):
            a, b = getattr(fresh.model, name), getattr(reused.model, name)
            if isinstance(a, np.ndarray):
                np.testing.assert_array_equal(a, b, err_msg=name)
        positions = np.array([[0.5, 0.1, 0.0213], [0.6, -0.1, 0.0178], [0.45, -0.05, 0.019]])
        for sim in (fresh, reused):
            sim.reset(positions, np.array([0.1, -0.2, 0.3]))
        for action in np.random.default_rng(0).uniform(-1, 1, (30, 4)):
            fresh.step(action)
            reused.step(action)
        np.testing.assert_array_equal(fresh.data.qpos, reused.data.qpos)
        np.testing.assert_array_equal(fresh.render("overhead", 64, 64), reused.render("overhead", 64, 64))
        with pytest.raises(ValueError, match="shapes"):
            reused.restyle(list(reversed(wanted)))
    finally:
        fresh.close()
        reused.close()
