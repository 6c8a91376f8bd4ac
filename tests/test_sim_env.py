"""The MuJoCo Panda scene, IK control and the gymnasium envs: rendering, spaces, seeding, bad input, instability."""

import gymnasium as gym
import numpy as np
import pytest

import affordhub.sim  # noqa: F401  (registers the envs)
from affordhub.sim import ENV_IDS, TASK_NAMES, env_id
from affordhub.sim.scene import COLORS, MAX_EE_STEP, ObjectSpec, TableTopSim


@pytest.fixture(scope="module")
def push_env():
    env = gym.make(env_id("push"), goal_index=0, image_size=64, render_mode="rgb_array")
    yield env
    env.close()


def _color_pixels(image: np.ndarray, color: str) -> int:
    target = np.array(COLORS[color][:3]) * 255
    return int((np.abs(image.astype(float) - target).max(axis=-1) < 60).sum())


def test_env_ids_and_task_names():
    assert TASK_NAMES == ("push", "pick_place", "stack")
    assert env_id("push") == "affordhub/PandaPush-v0"
    assert env_id("pick_place") == "affordhub/PandaPickPlace-v0"
    for name in ENV_IDS.values():
        assert name in gym.registry
    with pytest.raises(ValueError, match="unknown task"):
        env_id("juggle")


def test_scene_renders_objects_at_64px():
    sim = TableTopSim([ObjectSpec("cube", "red"), ObjectSpec("cylinder", "blue")], max_render_size=(64, 64))
    try:
        sim.reset(np.array([[0.50, 0.08, 0.02], [0.60, -0.08, 0.02]]), np.zeros(2))
        image = sim.render("overhead", 64, 64)
        assert image.shape == (64, 64, 3) and image.dtype == np.uint8
        # A 4 cm object covers roughly 6x6 px from the overhead camera.
        assert 15 <= _color_pixels(image, "red") <= 80
        assert 15 <= _color_pixels(image, "blue") <= 80
        # Image up is +x, image left is +y: the red cube (y = +0.08) is left of the blue one.
        red_cols = np.nonzero(np.abs(image.astype(float) - np.array(COLORS["red"][:3]) * 255).max(-1) < 60)[1]
        blue_cols = np.nonzero(np.abs(image.astype(float) - np.array(COLORS["blue"][:3]) * 255).max(-1) < 60)[1]
        assert red_cols.mean() < blue_cols.mean()
    finally:
        sim.close()


def test_ik_tracks_a_target_with_the_gripper_down():
    sim = TableTopSim([ObjectSpec("cube", "red")], max_render_size=(64, 64))
    try:
        sim.reset(np.array([[0.62, 0.2, 0.02]]), np.zeros(1))
        for target in (np.array([0.45, 0.10, 0.10]), np.array([0.60, -0.15, 0.05]), np.array([0.50, 0.0, 0.20])):
            for _ in range(25):
                action = np.clip((target - sim.ee_position()) / MAX_EE_STEP, -1, 1)
                sim.step(np.array([*action, -1.0]))
            assert np.linalg.norm(sim.ee_position() - target) < 0.003
            z_axis = sim.data.site_xmat[sim.ee_site].reshape(3, 3)[:, 2]
            assert z_axis[2] < -0.999  # pointing straight down
        assert sim.instability() == ""
    finally:
        sim.close()


def test_observation_and_action_spaces(push_env):
    obs, info = push_env.reset(seed=3)
    assert set(obs) == {"pixels", "agent_pos", "goal_image"}
    assert obs["pixels"].shape == (64, 64, 3) and obs["pixels"].dtype == np.uint8
    assert obs["goal_image"].shape == (64, 64, 3) and obs["goal_image"].dtype == np.uint8
    assert obs["agent_pos"].shape == (4,) and obs["agent_pos"].dtype == np.float32
    assert push_env.observation_space.contains(obs)
    assert push_env.action_space == gym.spaces.Box(-1, 1, (4,), np.float32)
    assert info["is_success"] is False and info["unstable"] is False and info["unstable_reason"] == ""
    assert push_env.metadata["render_fps"] == 10
    unwrapped = push_env.unwrapped
    assert unwrapped.task.name == "push" and unwrapped.task.num_test_goals >= 2
    assert unwrapped.max_episode_steps == push_env.spec.max_episode_steps == 75  # the registry's, and TimeLimit's
    assert push_env.get_wrapper_attr("_max_episode_steps") == 75  # what lerobot-eval reads
    # The goal image differs from the current one: the block is elsewhere.
    assert np.abs(obs["goal_image"].astype(int) - obs["pixels"].astype(int)).sum() > 1000
    side = push_env.render()
    assert side.shape == (240, 320, 3) and side.dtype == np.uint8
    obs, reward, terminated, truncated, info = push_env.step(push_env.action_space.sample())
    assert push_env.observation_space.contains(obs)
    assert isinstance(reward, float) and not terminated and not truncated
    assert {"is_success", "unstable", "unstable_reason"} <= set(info)


def test_same_seed_gives_the_same_episode(push_env):
    actions = np.random.default_rng(0).uniform(-1, 1, (8, 4))

    def rollout(seed):
        obs, _ = push_env.reset(seed=seed)
        images, states = [obs["pixels"]], [obs["agent_pos"]]
        for action in actions:
            obs, *_ = push_env.step(action)
            images.append(obs["pixels"])
            states.append(obs["agent_pos"])
        return np.stack(images), np.stack(states), obs["goal_image"]

    first, second, other = rollout(11), rollout(11), rollout(12)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[0][0], other[0][0])  # another seed moves the start


def test_bad_actions_raise_and_out_of_range_actions_clip(push_env):
    push_env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN or inf"):
        push_env.step(np.array([0.0, np.nan, 0.0, 1.0]))
    with pytest.raises(ValueError, match="NaN or inf"):
        push_env.step(np.array([np.inf, 0.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="shape"):
        push_env.step(np.zeros(3))
    with pytest.raises(ValueError, match="shape"):
        push_env.step(np.zeros((1, 4)))
    push_env.reset(seed=5)
    big, *_ = push_env.step(np.array([5.0, -7.0, 3.0, 9.0]))
    push_env.reset(seed=5)
    clipped, *_ = push_env.step(np.array([1.0, -1.0, 1.0, 1.0]))
    np.testing.assert_array_equal(big["agent_pos"], clipped["agent_pos"])


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="goal_index"):
        gym.make(env_id("push"), goal_index=7)
    with pytest.raises(ValueError, match="unknown object colour"):
        gym.make(env_id("push"), objects=["mauve_cube"])
    with pytest.raises(ValueError, match="at least 2 objects"):
        gym.make(env_id("stack"), objects=["red_cube"])
    with pytest.raises(ValueError, match="unknown task"):
        gym.make("affordhub/PandaExplore-v0", task="juggle")


def test_unstable_simulation_is_reported_and_terminates(push_env):
    push_env.reset(seed=0)
    sim = push_env.unwrapped.sim
    address = sim.object_qpos_addresses[0]
    sim.data.qpos[address + 2] = -0.05  # the block is pushed into the table
    _, reward, terminated, _, info = push_env.step(np.zeros(4))
    assert info["unstable"] is True and "through the table" in info["unstable_reason"]
    assert terminated and reward == 0.0 and info["is_success"] is False
    push_env.reset(seed=0)
    sim.data.qvel[:] = np.nan
    _, _, terminated, _, info = push_env.step(np.zeros(4))
    assert info["unstable"] and terminated


def test_explore_env_and_held_out_objects():
    env = gym.make("affordhub/PandaExplore-v0", objects=["green_bar", "yellow_cylinder", "purple_cube"])
    try:
        obs, info = env.reset(seed=0)
        assert set(obs) == {"pixels", "agent_pos"} and env.observation_space.contains(obs)
        assert env.unwrapped.task is None and info["is_success"] is False
        assert _color_pixels(obs["pixels"], "yellow") > 10
    finally:
        env.close()


def test_truncates_at_max_episode_steps():
    from affordhub.sim.envs import PandaEnv

    env = PandaEnv(task="push", max_episode_steps=3)
    try:
        assert env.max_episode_steps == 3
        env.reset(seed=0)
        flags = [env.step(np.zeros(4))[3] for _ in range(3)]
        assert flags == [False, False, True]
    finally:
        env.close()


def test_observations_follow_lerobot_env_conventions(push_env):
    from lerobot.envs.utils import preprocess_observation

    obs, _ = push_env.reset(seed=0)
    batch = preprocess_observation({key: value[None] for key, value in obs.items()})
    assert tuple(batch["observation.image"].shape) == (1, 3, 64, 64)
    assert 0.0 <= float(batch["observation.image"].min()) and float(batch["observation.image"].max()) <= 1.0
    assert tuple(batch["observation.state"].shape) == (1, 4)
    assert "observation.goal_image" in batch


def test_goal_markers_appear_only_in_the_video_camera(push_env):
    push_env.reset(seed=0)
    sim = push_env.unwrapped.sim
    with_markers = push_env.render()
    plain = sim.render("side", *push_env.unwrapped.render_size)
    assert np.abs(with_markers.astype(int) - plain.astype(int)).sum() > 0
    np.testing.assert_array_equal(push_env.unwrapped._observation()["pixels"], sim.render("overhead", 64, 64))


def test_rendering_backend_errors_are_clear(monkeypatch):
    import sys

    from affordhub.sim import rendering

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    assert rendering.select_gl_backend() == ""  # mujoco is already imported: too late to choose
    monkeypatch.delitem(sys.modules, "mujoco")
    monkeypatch.setattr(rendering, "_library_loads", lambda name: False)
    with pytest.raises(rendering.RenderingUnavailableError, match="OSMesa"):
        rendering.select_gl_backend()
    monkeypatch.setattr(rendering, "_library_loads", lambda name: name == "OSMesa")
    assert rendering.select_gl_backend() == "osmesa"

    def broken_renderer(*args, **kwargs):
        raise RuntimeError("gladLoadGL error")

    monkeypatch.setattr(rendering.mujoco, "Renderer", broken_renderer)
    with pytest.raises(rendering.RenderingUnavailableError, match="MUJOCO_GL=.*gladLoadGL"):
        rendering.make_renderer(None, 64, 64)
