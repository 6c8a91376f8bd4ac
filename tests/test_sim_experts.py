"""Scripted experts reach the test goals (>= 90%), a random policy does not (near 0%)."""

import gymnasium as gym
import numpy as np
import pytest

import affordhub.sim  # noqa: F401  (registers the envs)
from affordhub.sim import TASK_NAMES, env_id
from affordhub.sim.experts import make_expert


def success_rate(task: str, goal_indices, seeds, policy: str = "expert") -> float:
    """Fraction of successful episodes over every (goal_index, seed) pair."""
    results = []
    for goal_index in goal_indices:
        env = gym.make(env_id(task), goal_index=goal_index)
        expert = make_expert(env)
        rng = np.random.default_rng(0)
        try:
            for seed in seeds:
                env.reset(seed=seed)
                expert.reset()
                done = False
                while not done:
                    action = expert.act() if policy == "expert" else rng.uniform(-1, 1, 4)
                    if policy == "expert":
                        assert action.shape == (4,) and action.dtype == np.float32
                        assert np.all(np.abs(action) <= 1.0)
                    _, _, terminated, truncated, info = env.step(action)
                    done = terminated or truncated
                assert not info["unstable"], info["unstable_reason"]
                results.append(info["is_success"])
        finally:
            env.close()
    return float(np.mean(results))


@pytest.mark.parametrize("task", TASK_NAMES)
def test_expert_reaches_test_and_random_goals(task):
    assert success_rate(task, [0, 1, None], seeds=range(3)) >= 0.9


@pytest.mark.parametrize("task", TASK_NAMES)
def test_random_policy_scores_near_zero(task):
    assert success_rate(task, [0, 1], seeds=range(2), policy="random") <= 0.25


def test_expert_rebinds_to_a_new_episode_without_reset():
    env = gym.make(env_id("push"), goal_index=None)
    try:
        expert = make_expert(env)
        env.reset(seed=1)
        expert.reset()
        first_goal = expert.policy.goal_xy.copy()
        env.reset(seed=2)
        expert.act()  # no reset(): the expert must follow the new goal
        assert not np.allclose(expert.policy.goal_xy, first_goal)
    finally:
        env.close()
    with pytest.raises(ValueError, match="no task"):
        make_expert(gym.make("affordhub/PandaExplore-v0"))


@pytest.mark.slow
@pytest.mark.parametrize("task", TASK_NAMES)
@pytest.mark.parametrize("goal_index", [0, 1, None])
def test_expert_50_seeds(task, goal_index):
    assert success_rate(task, [goal_index], seeds=range(50)) >= 0.9


@pytest.mark.slow
@pytest.mark.parametrize("task", TASK_NAMES)
def test_random_policy_30_episodes(task):
    assert success_rate(task, [0, 1, None], seeds=range(10), policy="random") <= 0.05


def test_table_goals_push_pushes_on_table_pick_place_goals_and_picks_the_rest():
    """`table_goals="push"`: a pick_place test goal (on the table) is pushed there with the gripper closed and
    reached; a lifted random goal is still picked; the default stays the task's pick-and-place expert."""
    from affordhub.sim.experts import CLOSE, PickPlaceExpert, PushExpert

    env = gym.make(env_id("pick_place"), goal_index=0, action_mode="position", max_episode_steps=25)
    try:
        expert = make_expert(env, table_goals="push")
        env.reset(seed=0)
        expert.reset()
        assert isinstance(expert.policy, PushExpert)
        done = False
        while not done:
            action = expert.act()
            assert action[3] == CLOSE  # a push never opens the gripper
            _, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        assert info["is_success"]
        default = make_expert(env)
        default.reset()
        assert isinstance(default.policy, PickPlaceExpert)
    finally:
        env.close()
    env = gym.make(env_id("pick_place"), goal_index=None)
    try:
        expert = make_expert(env, table_goals="push")
        lifted = next(s for s in range(50) if env.reset(seed=s) and env.unwrapped.episode.goal_positions[0, 2] > 0.05)
        env.reset(seed=lifted)
        expert.reset()
        assert isinstance(expert.policy, PickPlaceExpert)
    finally:
        env.close()
    with pytest.raises(ValueError, match="unknown table_goals"):
        make_expert(env, table_goals="always")
