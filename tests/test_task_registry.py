"""One task registry: everything that lists or describes tasks reads `affordhub.sim.registry`."""

import gymnasium as gym

from affordhub.sim.registry import EXPLORE, TASK_NAMES, TASKS, make_task, task_info


def test_registry_rows_match_their_task_classes():
    assert TASK_NAMES == ("push", "pick_place", "stack")
    for name, info in TASKS.items():
        task = make_task(name)
        assert task.name == info.name == name
        assert task.num_test_goals == 2 and info.max_episode_steps > 0 and info.title and info.description


def test_gymnasium_registration_uses_the_registry_episode_length():
    import affordhub.sim.registration  # noqa: F401

    for info in (*TASKS.values(), EXPLORE):
        assert gym.spec(info.env_id).max_episode_steps == info.max_episode_steps


def test_listings_derive_from_the_registry():
    from affordhub.commands.eval import DEFAULT_TASKS
    from affordhub.evaluation.envs import PandaSuite
    from affordhub.evaluation.report import task_title
    from affordhub.sim import ENV_IDS

    assert DEFAULT_TASKS == "push,pick_place,stack"
    assert PandaSuite().task_names() == TASK_NAMES
    assert [task_title(t) for t in TASK_NAMES] == ["Pushing", "Pick and Place", "Stacking"]
    assert ENV_IDS == {**{n: i.env_id for n, i in TASKS.items()}, "explore": EXPLORE.env_id}


def test_unknown_task_is_a_clear_error():
    import pytest

    with pytest.raises(ValueError, match="unknown task 'juggle'; choose one of push, pick_place, stack"):
        task_info("juggle")
