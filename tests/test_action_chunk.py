"""Action chunking of the keypoint_state head: chunk targets, the action queue, save/load, exploration."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from test_exploration import TINY, TOY, models, synthetic_episode  # noqa: F401  (models is a fixture)

from affordhub.cli import main as cli_main
from affordhub.exploration.learner import BehaviourCloning, use_action_head
from affordhub.exploration.relabel import action_chunk_indices
from affordhub.keys import ACTION, OBS_GOAL_IMAGE, OBS_IMAGE, OBS_STATE
from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy


def chunk_policy(chunk: int, seed: int = 0) -> AffordancePolicy:
    """A tiny policy with a freshly initialised keypoint_state head predicting `chunk` actions."""
    torch.manual_seed(seed)
    policy = AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="action", **TINY))
    use_action_head(policy, "keypoint_state", chunk)
    return policy.eval()


def observation(rng: np.random.Generator, batch: int = 1) -> dict[str, torch.Tensor]:
    return {
        OBS_IMAGE: torch.from_numpy(rng.uniform(0, 1, (batch, 3, 32, 32))).float(),
        OBS_GOAL_IMAGE: torch.from_numpy(rng.uniform(0, 1, (batch, 3, 32, 32))).float(),
        OBS_STATE: torch.tensor([[0.5, 0.0, 0.1, 0.04]] * batch) + torch.from_numpy(rng.normal(0, 0.02, (batch, 4))),
    }


def test_chunk_indices_are_the_next_actions_padded_with_the_last():
    t, lengths = torch.tensor([0, 3, 4, 0]), torch.tensor([5, 5, 5, 1])
    assert action_chunk_indices(t, lengths, 3).tolist() == [[0, 1, 2], [3, 4, 4], [4, 4, 4], [0, 0, 0]]
    assert action_chunk_indices(t, lengths, 1).tolist() == [[0], [3], [4], [0]]
    with pytest.raises(ValueError, match="chunk must be >= 1"):
        action_chunk_indices(t, lengths, 0)


def test_bc_chunk_targets_come_from_the_same_trajectory_in_order():
    """Each target chunk is a_t .. a_{t+k-1} of o_t's own episode (frames and actions say which episode and step),
    the last action repeated past its end; the loss is the chunk's MSE."""
    policy = chunk_policy(4)
    bc = BehaviourCloning(policy, lr=1e-3, batch_size=512, relabel="final")
    rng = np.random.default_rng(0)
    steps = [3, 7, 1, 5]
    for index, n in enumerate(steps):
        episode = synthetic_episode(index, n, rng)
        frames = np.zeros((n + 1, 32, 32, 3), np.uint8)
        frames[:, 0, 0, 0], frames[:, 0, 0, 1] = index, np.arange(n + 1)
        actions = np.stack([np.full(n, index), np.arange(n), np.zeros(n), np.zeros(n)], 1) / 100
        bc.add(type(episode)(**{**episode.__dict__, "frames": frames, "actions": actions.astype(np.float32)}))
    current, _, target, _ = bc.relabelled_batch(torch.Generator().manual_seed(1))
    assert target.shape == (512, 4, 4)
    episode, t = current[:, 0, 0, 0].long(), current[:, 1, 0, 0].long()
    last = torch.tensor(steps)[episode] - 1
    for j in range(4):
        assert torch.allclose(target[:, j, 0], episode.float() / 100)
        assert torch.allclose(target[:, j, 1], torch.minimum(t + j, last).float() / 100)
    assert np.isfinite(bc.update(2, torch.Generator().manual_seed(2)))


def test_select_action_executes_the_chunk_open_loop_then_replans():
    policy = chunk_policy(3)
    rng = np.random.default_rng(0)
    observations = [observation(rng) for _ in range(7)]
    plans = [policy.predict_action_chunk(observations[step]) for step in (0, 3, 6)]
    assert plans[0].shape == (1, 3, 4) and not torch.allclose(plans[0][:, 0], plans[0][:, 1])
    calls = []
    predict = policy.predict_action_chunk
    policy.predict_action_chunk = lambda batch: calls.append(1) or predict(batch)
    policy.reset()
    actions = [policy.select_action(obs) for obs in observations]
    assert len(calls) == 3  # planned at steps 0, 3 and 6 only
    expected = [plans[step // 3][:, step % 3] for step in range(7)]
    assert all(torch.allclose(a, e, atol=1e-6) for a, e in zip(actions, expected))
    policy.reset()  # a new episode forgets the rest of the chunk
    assert torch.allclose(policy.select_action(observations[1]), predict(observations[1])[:, 0], atol=1e-6)
    assert policy.select_action(observation(rng, batch=2)).shape == (2, 4)  # another batch: plans afresh
    assert len(calls) == 5


def test_chunk_option_round_trips_and_is_checked(tmp_path):
    policy = chunk_policy(4)
    rng = np.random.default_rng(1)
    obs = observation(rng)
    policy.save_pretrained(tmp_path / "policy")
    loaded = AffordancePolicy.from_pretrained(tmp_path / "policy").eval()
    assert loaded.config.action_chunk == 4 and loaded.config.action_delta_indices == [0, 1, 2, 3]
    assert torch.allclose(loaded.predict_action_chunk(obs), policy.predict_action_chunk(obs))
    loaded.config.stage = "action"
    batch = {**obs, ACTION: torch.zeros(1, 4, 4)}
    loss, _ = loaded.forward(batch)  # lerobot-train's batch: the next 4 actions per frame
    assert torch.isfinite(loss)
    assert AffordanceConfig().action_delta_indices is None
    with pytest.raises(ValueError, match="action_chunk 2 needs action_head_type 'keypoint_state'"):
        AffordanceConfig(action_chunk=2, action_head_type="keypoint")
    with pytest.raises(ValueError, match="action_chunk must be an integer"):
        AffordanceConfig(action_chunk=0, action_head_type="keypoint_state")


def test_exploration_plans_chunks_and_saves_the_option(models, tmp_path):  # noqa: F811
    """`affordhub explore --action-chunk 3`: the run and its policy folder keep the option, `affordhub eval`'s
    adapter acts with it; a rollout without noise executes each planned chunk open loop."""
    from affordhub.evaluation.policies import PretrainedPolicy
    from affordhub.exploration.rollout import ExploreConfig, RolloutContext

    out = tmp_path / "run"
    args = [
        "explore",
        "--goals",
        "oracle",
        "--encoder",
        str(models / "ours"),
        "--out",
        str(out),
        *TOY,
        "--learner",
        "paper",
    ]
    assert cli_main([*args, "--no-dataset", "--head", "keypoint_state", "--action-chunk", "3"]) == 0
    assert json.loads((out / "run.json").read_text())["action_chunk"] == 3
    directory = out / "policy"
    assert AffordancePolicy.from_pretrained(directory).config.action_chunk == 3
    assert json.loads((directory / "training_metadata.json").read_text())["exploration"]["action_chunk"] == 3
    adapter = PretrainedPolicy(directory)
    obs = {"pixels": np.zeros((32, 32, 3), np.uint8), "goal_image": np.zeros((32, 32, 3), np.uint8)}
    adapter.reset(None, 0)
    assert adapter.act({**obs, "agent_pos": np.zeros(4, np.float32)}, "push").shape == (4,)
    with pytest.raises(ValueError, match="action_chunk must be 1"):
        ExploreConfig(method="oracle", encoder="x", head="keypoint", action_chunk=3)

    config = ExploreConfig(
        method="oracle", encoder=str(models / "ours"), head="keypoint_state", action_chunk=3, episode_steps=4,
        noise_std=0.0, image_size=32,
    )  # fmt: skip
    context = RolloutContext(config)
    try:
        episode = context.run(0)
    finally:
        context.close()
    policy = context.policy

    def plan(step: int) -> torch.Tensor:
        image = torch.from_numpy(episode.frames[step][None]).permute(0, 3, 1, 2).float() / 255
        goal = torch.from_numpy(episode.goal_image[None]).permute(0, 3, 1, 2).float() / 255
        codes = policy.encode(image)
        state = torch.from_numpy(episode.states[step][None])
        return policy._action_chunk(codes, policy.encode(goal), image, goal, state)[0].clamp(-1, 1)

    first, second = plan(0), plan(3)
    torch.testing.assert_close(torch.from_numpy(episode.actions[:3]), first, atol=1e-5, rtol=0)
    torch.testing.assert_close(torch.from_numpy(episode.actions[3]), second[0], atol=1e-5, rtol=0)
