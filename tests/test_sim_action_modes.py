"""Action modes, the retreat, seeded start poses and interaction statistics of the Panda envs."""

import itertools

import gymnasium as gym
import numpy as np
import pytest

import affordhub.sim  # noqa: F401  (registers the envs)
from affordhub.sim import TASK_NAMES, env_id
from affordhub.sim.experts import make_expert
from affordhub.sim.interaction import interaction_stats, summarize_interactions
from affordhub.sim.rendering import mujoco
from affordhub.sim.scene import (
    POSITION_BOX_HIGH,
    POSITION_BOX_LOW,
    POSITION_TOLERANCE,
    ObjectSpec,
    TableTopSim,
    position_action,
    position_target,
)


def run_expert(task: str, action_mode: str, seed: int, goal_index=0, retreat: bool = False):
    """One scripted episode; returns (env, last info, last observation). The caller closes the env."""
    env = gym.make(env_id(task), goal_index=goal_index, action_mode=action_mode, retreat=retreat)
    expert = make_expert(env)
    obs, info = env.reset(seed=seed)
    expert.reset()
    while True:
        obs, _, terminated, truncated, info = env.step(expert.act())
        if terminated or truncated:
            return env, info, obs


def test_position_targets_are_reached_over_the_whole_box():
    sim = TableTopSim([ObjectSpec("cube", "red")], max_render_size=(64, 64))
    try:
        sim.reset(np.array([[0.9, 0.4, 0.02]]), np.zeros(1))  # the object out of the way
        corners = [np.array(c) for c in itertools.product(*zip(POSITION_BOX_LOW, POSITION_BOX_HIGH))]
        rng = np.random.default_rng(0)
        # every corner, each followed by the opposite one (the longest moves), then random targets
        targets = [t for c in corners for t in (c, POSITION_BOX_LOW + POSITION_BOX_HIGH - c)]
        targets += [position_target(rng.uniform(-1, 1, 3)) for _ in range(6)]
        for target in targets:
            sim.move_to(target, -1.0)
            assert np.linalg.norm(sim.ee_position() - target) < POSITION_TOLERANCE, target
            z_axis = sim.data.site_xmat[sim.ee_site].reshape(3, 3)[:, 2]
            assert z_axis[2] < -0.999  # gripper still pointing down
        assert sim.instability() == ""
        assert np.isnan(sim.object_visibility()[0])  # out of the camera's view, not occluded
    finally:
        sim.close()


def test_position_actions_map_linearly_onto_the_box():
    np.testing.assert_allclose(position_target([-1, -1, -1]), POSITION_BOX_LOW)
    np.testing.assert_allclose(position_target([1, 1, 1]), POSITION_BOX_HIGH)
    np.testing.assert_allclose(position_target([0, 0, 0]), (POSITION_BOX_LOW + POSITION_BOX_HIGH) / 2)
    point = np.array([0.5, -0.1, 0.05])
    np.testing.assert_allclose(position_target(position_action(point)), point)
    np.testing.assert_allclose(position_action([5.0, -5.0, 0.05]), [1.0, -1.0, position_action(point)[2]])
    env = gym.make(env_id("push"), goal_index=0, action_mode="position")
    try:
        env.reset(seed=0)
        obs, *_ = env.step(np.array([1.0, -1.0, 0.0, -1.0]))
        target = position_target([1.0, -1.0, 0.0])
        assert np.linalg.norm(obs["agent_pos"][:3] - target) < POSITION_TOLERANCE
        assert env.metadata["render_fps"] == 2 and env.unwrapped.control_hz == 2
    finally:
        env.close()
    with pytest.raises(ValueError, match="action_mode"):
        gym.make(env_id("push"), action_mode="velocity")
    with pytest.raises(ValueError, match="start_pose"):
        gym.make(env_id("push"), start_pose="anywhere")


@pytest.mark.parametrize("action_mode", ["delta", "position"])
@pytest.mark.parametrize("task", TASK_NAMES)
def test_experts_succeed_in_both_modes(task, action_mode):
    for goal_index, seed in [(0, 0), (1, 1), (None, 2)]:
        env, info, _ = run_expert(task, action_mode, seed, goal_index)
        env.close()
        assert info["is_success"] and not info["unstable"], (goal_index, seed, info)


@pytest.mark.slow
@pytest.mark.parametrize("action_mode", ["delta", "position"])
@pytest.mark.parametrize("task", TASK_NAMES)
def test_experts_succeed_90_percent_over_50_seeds(task, action_mode):
    successes = []
    for seed in range(50):
        env, info, _ = run_expert(task, action_mode, seed, goal_index=[0, 1, None][seed % 3])
        env.close()
        successes.append(info["is_success"])
    assert np.mean(successes) >= 0.9


def _vanished_arm_positions(sim: TableTopSim, substeps: int) -> np.ndarray:
    """Where the objects end up if the arm vanished instead of retreating (a leaning object still falls)."""
    data = mujoco.MjData(sim.model)
    mujoco.mj_copyData(data, sim.model, sim.data)
    data.qpos[sim.arm_qpos_addresses] = sim.start_arm_qpos
    data.qvel[:] = 0.0
    data.ctrl[sim.arm_actuators] = sim.start_arm_qpos
    for _ in range(substeps):
        mujoco.mj_step(sim.model, data)
    return data.qpos[sim._object_position_index].copy()


@pytest.mark.parametrize("action_mode", ["delta", "position"])
@pytest.mark.parametrize("task", TASK_NAMES)
def test_retreat_leaves_objects_in_place_and_unoccluded(task, action_mode):
    env, info, _ = run_expert(task, action_mode, seed=0)
    try:
        sim = env.unwrapped.sim
        assert info["is_success"]
        before = sim.object_positions().copy()
        expected = _vanished_arm_positions(sim, 2000)
        steps = sum(1 for _ in sim.retreat())
        after = sim.object_positions().copy()
        assert 3 <= steps <= 25
        assert np.linalg.norm(after - expected, axis=1).max() < 0.005
        # ... and near where they were (a held object is put down straight below first, so compare xy)
        assert np.linalg.norm((after - before)[:, :2], axis=1).max() < 0.01
        assert sim.object_visibility().min() == 1.0  # every object in view, none of it hidden by the arm
        assert env.unwrapped.task.is_success(sim, env.unwrapped.episode)
    finally:
        env.close()


def test_retreat_option_makes_the_final_observation_the_retreated_frame():
    env, info, obs = run_expert("stack", "position", seed=1, retreat=True)
    try:
        unwrapped = env.unwrapped
        assert info["is_success"] and info["retreat_steps"] >= 3
        assert info["elapsed_steps"] < unwrapped.max_episode_steps  # retreat steps are not policy steps
        np.testing.assert_allclose(
            unwrapped.sim.data.qpos[unwrapped.sim.arm_qpos_addresses], unwrapped.sim.start_arm_qpos, atol=2e-3
        )
        # The final frame looks like the goal image: same arm pose, the objects where the goal shows them.
        difference = np.abs(obs["pixels"].astype(int) - obs["goal_image"].astype(int)).max(axis=-1)
        assert (difference > 60).sum() < 40
        assert info["interaction"]["stacked"] and info["interaction"]["lifted"]
    finally:
        env.close()


def test_random_start_poses_are_seeded_and_in_range():
    from affordhub.sim.envs import RANDOM_START_HIGH, RANDOM_START_LOW

    env = gym.make(env_id("explore"), start_pose="random", action_mode="position")
    try:
        starts = []
        for seed in (0, 0, 1, 2):
            obs, _ = env.reset(seed=seed)
            starts.append(obs["agent_pos"][:3])
        np.testing.assert_array_equal(starts[0], starts[1])
        assert not np.allclose(starts[0], starts[2])
        for start in starts:
            assert np.all(start > RANDOM_START_LOW - 0.003) and np.all(start < RANDOM_START_HIGH + 0.003)
    finally:
        env.close()


def test_interaction_stats_on_scripted_episodes():
    push_env, push_info, _ = run_expert("push", "position", seed=0)
    push_env.close()
    push = push_info["interaction"]
    assert push["moved"] and not push["lifted"] and not push["stacked"] and push["final_displacement"] > 0.08
    stack_env, stack_info, _ = run_expert("stack", "delta", seed=0)
    stack_env.close()
    stack = stack_info["interaction"]
    assert stack["moved"] and stack["lifted"] and stack["stacked"] and stack["resting_on"] == [[0, 1]]
    assert stack["lifted_objects"] == [0]
    idle = gym.make(env_id("explore"), action_mode="delta", retreat=True)
    try:
        idle.reset(seed=0)
        done = False
        while not done:
            _, _, terminated, truncated, info = idle.step(np.array([0.0, 0.0, 0.0, -1.0]))
            done = terminated or truncated
        assert not info["interaction"]["moved"] and not info["interaction"]["lifted"]
        assert not info["interaction"]["stacked"] and info["interaction"]["final_displacement"] < 0.002
    finally:
        idle.close()
    summary = summarize_interactions([push, stack, info["interaction"]])
    assert summary["episodes"] == 3 and summary["moved"] == pytest.approx(2 / 3)
    assert summary["lifted"] == pytest.approx(1 / 3) and summary["stacked"] == pytest.approx(1 / 3)


def test_interaction_stats_thresholds():
    start = np.array([[0.5, 0.0, 0.02], [0.6, 0.0, 0.02]])
    nudged = start + [[0.015, 0.0, 0.0], [0.0, 0.0, 0.0]]
    assert not interaction_stats([start, nudged], [0.02, 0.02]).moved
    pushed = start + [[0.025, 0.0, 0.0], [0.0, 0.0, 0.0]]
    assert interaction_stats([start, pushed], [0.02, 0.02]).moved_objects == (0,)
    up = start + [[0.0, 0.0, 0.035], [0.0, 0.0, 0.0]]
    stats = interaction_stats([start, up, start], [0.02, 0.02])
    assert stats.lifted_objects == (0,) and stats.final_displacement == (0.0, 0.0)
    on_top = np.array([[0.6, 0.005, 0.061], [0.6, 0.0, 0.02]])
    assert interaction_stats([start, on_top], [0.021, 0.02]).resting_on == ((0, 1),)
    assert not interaction_stats([start, on_top], [0.021, 0.02], touched_at_end=[True, False]).stacked
    with pytest.raises(ValueError, match="shape"):
        interaction_stats(np.zeros((0, 2, 3)), [0.02, 0.02])
