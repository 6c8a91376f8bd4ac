"""Exploration + relabelled BC: relabelling, learning, every method through the CLI, resume, workers, packaging."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from affordhub.cli import main as cli_main
from affordhub.exploration.buffer import EpisodeRecord
from affordhub.exploration.learner import BehaviourCloning
from affordhub.exploration.relabel import sample_relabelled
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
TOY = [
    "--episodes",
    "4",
    "--episode-steps",
    "3",
    "--episodes-per-round",
    "2",
    "--updates-per-round",
    "3",
    "--batch-size",
    "8",
    "--no-progress",
]


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """A tiny affordance policy (encoder + 'ours' goals) and untrained tiny CVAE / Pix2Pix goal models."""
    from affordhub.baselines import CVAEConfig, CVAEGoalModel, Pix2PixConfig, Pix2PixGoalModel

    root = tmp_path_factory.mktemp("models")
    torch.manual_seed(0)
    AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="prior", **TINY)).save_pretrained(
        root / "ours"
    )
    CVAEGoalModel(CVAEConfig(image_size=32, channels=(32, 64, 128))).save_pretrained(root / "cvae")
    Pix2PixGoalModel(Pix2PixConfig(image_size=32, ngf=8, ndf=8)).save_pretrained(root / "pix2pix")
    return root


def synthetic_episode(index: int, steps: int, rng: np.random.Generator) -> EpisodeRecord:
    """An episode whose code grids say (episode, frame) and whose actions are a function of o_t and o_T."""
    codes = np.zeros((steps + 1, 2, 2), np.int16)
    codes[:, 0, 0] = index
    codes[:, 0, 1] = np.arange(steps + 1)
    codes[:, 1] = rng.integers(0, 32, (steps + 1, 2))
    actions = np.tanh(
        np.stack(
            [
                codes[:-1, 1, 0] / 16 - 1,
                codes[:-1, 1, 1] / 16 - 1,
                np.full(steps, codes[-1, 1, 0] / 16 - 1),
                np.full(steps, index % 2 * 2 - 1.0),
            ],
            1,
        )
    )
    return EpisodeRecord(
        index=index,
        frames=np.zeros((steps + 1, 4, 4, 3), np.uint8),
        codes=codes,
        states=np.zeros((steps + 1, 4), np.float32),
        actions=actions.astype(np.float32),
        goal_image=np.zeros((4, 4, 3), np.uint8),
        goal_codes=codes[0],
        object_positions=np.zeros((steps + 2, 1, 3), np.float32),
    )


def test_relabelled_goals_are_later_frames_of_the_same_trajectory():
    lengths = torch.tensor([1, 5, 2, 9])
    generator = torch.Generator().manual_seed(0)
    episode, t, goal = sample_relabelled(lengths, 4000, "final", generator)
    assert torch.equal(goal, lengths[episode]) and bool(((0 <= t) & (t < lengths[episode])).all())
    episode, t, goal = sample_relabelled(lengths, 4000, "future", generator)
    assert bool(((t < goal) & (goal <= lengths[episode])).all())
    assert set(torch.unique(episode).tolist()) == {0, 1, 2, 3}
    assert set(goal[episode == 3].tolist()) == set(range(1, 10))  # every later frame can be the goal
    with pytest.raises(ValueError, match="unknown relabelling"):
        sample_relabelled(lengths, 4, "past", generator)

    # Through the learner's batches: the goal code grid comes from the same episode, a later frame.
    policy = AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="action", **TINY))
    rng = np.random.default_rng(0)
    for strategy in ("final", "future"):
        bc = BehaviourCloning(policy, lr=1e-3, batch_size=512, relabel=strategy)
        steps = [3, 7, 1, 4]
        for index, n in enumerate(steps):
            bc.add(synthetic_episode(index, n, rng))
        current, goal, _, _ = bc.relabelled_batch(torch.Generator().manual_seed(1))
        assert torch.equal(current[:, 0, 0], goal[:, 0, 0])  # same episode, never another
        assert bool((goal[:, 0, 1] > current[:, 0, 1]).all())
        if strategy == "final":
            assert torch.equal(goal[:, 0, 1], torch.tensor(steps)[current[:, 0, 0].long()])


def blob_episode(index: int, steps: int, rng: np.random.Generator, size: int = 32) -> EpisodeRecord:
    """An episode of frames each showing one white square at a random place; a_t = (where it is in o_t, where it is
    in o_T), so a pixel head can learn the actions from (o_t, o_g = o_T) and nothing else."""
    corners = rng.integers(0, size - 4, (steps + 1, 2))
    frames = np.zeros((steps + 1, size, size, 3), np.uint8)
    for frame, (x, y) in zip(frames, corners):
        frame[y : y + 4, x : x + 4] = 255
    where = corners / (size - 4) * 1.6 - 0.8  # in [-0.8, 0.8]
    actions = np.concatenate([where[:-1], np.repeat(where[-1:], steps, 0)], 1).astype(np.float32)
    episode = synthetic_episode(index, steps, rng)
    return EpisodeRecord(**{**episode.__dict__, "frames": frames, "actions": actions})


def test_bc_loss_falls_on_a_tiny_buffer():
    torch.manual_seed(0)
    policy = AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="action", **TINY))
    bc = BehaviourCloning(policy, lr=3e-3, batch_size=64, relabel="final")
    rng = np.random.default_rng(0)
    for index in range(4):
        episode = synthetic_episode(index, 6, rng)
        codes = rng.integers(0, 32, (7, 4, 4)).astype(np.int16)  # the tiny model's 4x4 code grids
        bc.add(EpisodeRecord(**{**episode.__dict__, "codes": codes}))
    generator = torch.Generator().manual_seed(0)
    first = bc.update(5, generator)
    bc.update(300, generator)
    last = bc.update(5, generator)
    assert last < 0.3 * first


def test_keypoint_head_bc_loss_falls_and_it_reads_where_things_are():
    """The pixel head learns a_t = (square in o_t, square in o_g) by relabelled BC, also for unseen squares; its
    action depends on the images of o_t and o_g, not on their codes."""
    from affordhub.exploration.learner import use_action_head
    from affordhub.policies.affordance.keypoint_head import KeypointActionHead

    torch.manual_seed(0)
    policy = AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="action", **TINY))
    use_action_head(policy, "keypoint")
    assert policy.config.action_head_type == "keypoint" and isinstance(policy.action_head, KeypointActionHead)
    bc = BehaviourCloning(policy, lr=3e-3, batch_size=32, relabel="final")
    rng = np.random.default_rng(1)
    for index in range(24):
        bc.add(blob_episode(index, 6, rng))
    generator = torch.Generator().manual_seed(0)
    first = bc.update(5, generator)
    bc.update(300, generator)
    last = bc.update(5, generator)
    assert last < 0.1 * first
    codes = torch.zeros(2, 4, 4, dtype=torch.long)
    for seed in range(3):
        test = blob_episode(99, 1, np.random.default_rng(100 + seed))
        images = torch.from_numpy(test.frames).permute(0, 3, 1, 2).float() / 255
        with torch.no_grad():
            predicted = policy._action(codes[:1], codes[1:], images[:1], images[1:])[0]
            other_codes = policy._action(codes[:1] + 3, codes[1:] + 5, images[:1], images[1:])[0]
        assert torch.equal(predicted, other_codes)
        assert float((predicted - torch.from_numpy(test.actions[0])).abs().max()) < 0.15
    with pytest.raises(ValueError, match="needs the images of o_t"):
        policy._action(codes[:1], codes[1:])


def state_episode(index: int, steps: int, rng: np.random.Generator) -> EpisodeRecord:
    """A blob episode whose states are random hand poses and whose actions need them: the target is the hand's
    position plus an offset toward where the square is in o_T; the gripper closes when the hand is open."""
    from affordhub.sim.scene import POSITION_BOX_HIGH, POSITION_BOX_LOW, position_action

    episode = blob_episode(index, steps, rng)
    ee = rng.uniform(POSITION_BOX_LOW + 0.03, POSITION_BOX_HIGH - 0.03, (steps + 1, 3))
    opening = rng.uniform(0.0, 0.08, (steps + 1, 1))
    states = np.concatenate([ee, opening], 1).astype(np.float32)
    here = np.stack([position_action(p) for p in ee[:-1]])
    offset = 0.3 * episode.actions[:, 2:4]  # toward the square of o_T
    gripper = np.where(opening[:-1] > 0.04, 1.0, -1.0)
    actions = np.concatenate([here[:, :2] + offset, here[:, 2:3], gripper], 1).astype(np.float32)
    return EpisodeRecord(**{**episode.__dict__, "states": states, "actions": actions})


def test_state_keypoint_head_learns_from_the_state_and_the_images():
    """The keypoint_state head learns actions that need both the hand's state and the goal image by relabelled
    BC, for unseen episodes too; moving the hand moves its target; without a state it refuses."""
    from affordhub.exploration.learner import use_action_head
    from affordhub.policies.affordance.keypoint_head import StateKeypointActionHead
    from affordhub.sim.scene import POSITION_BOX_HIGH, POSITION_BOX_LOW

    torch.manual_seed(0)
    policy = AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="action", **TINY))
    use_action_head(policy, "keypoint_state")
    assert isinstance(policy.action_head, StateKeypointActionHead)
    bc = BehaviourCloning(policy, lr=3e-3, batch_size=32, relabel="final")
    rng = np.random.default_rng(2)
    for index in range(24):
        bc.add(state_episode(index, 6, rng))
    generator = torch.Generator().manual_seed(0)
    first = bc.update(5, generator)
    bc.update(400, generator)
    last = bc.update(5, generator)
    assert last < 0.1 * first
    codes = torch.zeros(2, 4, 4, dtype=torch.long)
    for seed in range(3):
        test = state_episode(99, 1, np.random.default_rng(100 + seed))
        images = torch.from_numpy(test.frames).permute(0, 3, 1, 2).float() / 255
        state = torch.from_numpy(test.states[:1])
        with torch.no_grad():
            predicted = policy._action(codes[:1], codes[1:], images[:1], images[1:], state)[0]
            moved = state.clone()
            moved[0, 0] += 0.05  # the hand 5 cm further in x: the target follows
            shifted = policy._action(codes[:1], codes[1:], images[:1], images[1:], moved)[0]
        assert float((predicted - torch.from_numpy(test.actions[0])).abs().max()) < 0.2
        expected_shift = 2 * 0.05 / (POSITION_BOX_HIGH[0] - POSITION_BOX_LOW[0])
        assert abs(float(shifted[0] - predicted[0]) - expected_shift) < 0.1
    with pytest.raises(ValueError, match="needs 'observation.state'"):
        policy._action(codes[:1], codes[1:], images[:1], images[1:])


def test_head_ensemble_acts_on_the_mean_of_independent_members():
    """`action_ensemble` E: E differently initialized keypoint_state heads; the chunk is their mean chunk, the BC
    loss their mean loss (each member's gradient is the one it gets alone); other heads and several modes refuse."""
    from affordhub.exploration.learner import reset_parameters, use_action_head
    from affordhub.policies.affordance.keypoint_head import StateKeypointEnsemble

    policy = AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="action", **TINY))
    use_action_head(policy, "keypoint_state", action_chunk=2, action_ensemble=3)
    head = policy.action_head
    assert isinstance(head, StateKeypointEnsemble) and len(head.members) == 3
    reset_parameters(head, 7)
    first, second = (dict(m.named_parameters())["mlp.0.weight"] for m in head.members[:2])
    assert not torch.equal(first, second)
    images, goals = torch.rand(5, 3, 32, 32), torch.rand(5, 3, 32, 32)
    state = torch.rand(5, 4) * torch.tensor([0.6, 0.3, 0.2, 0.08])
    with torch.no_grad():
        members = torch.stack([m.chunk(images, goals, state) for m in head.members])
        assert torch.allclose(head.chunk(images, goals, state), members.mean(0))
        assert torch.allclose(head(images, goals, state), members.mean(0)[:, 0])
        target = torch.rand(5, 2, 4)
        losses = torch.stack([m.loss(images, goals, state, target) for m in head.members])
        assert torch.allclose(head.loss(images, goals, state, target), losses.mean())
    with pytest.raises(ValueError, match="action_ensemble 2 needs action_head_type 'keypoint_state'"):
        AffordanceConfig.from_preset("small", action_ensemble=2)
    with pytest.raises(ValueError, match="with action_modes 1"):
        AffordanceConfig.from_preset("small", action_head_type="keypoint_state", action_modes=2, action_ensemble=2)


def paper_unless_named(extra) -> list[str]:
    """`--learner paper` unless `extra` names a learner: these tests vary the paper's learner flag by flag."""
    return [] if "--learner" in extra else ["--learner", "paper"]


def run_explore(out: Path, goals: str, models: Path, *extra: str) -> int:
    encoder = ["--encoder", str(models / "ours")] if not goals.startswith("ours") else []
    return cli_main(
        ["explore", "--goals", goals, *encoder, "--out", str(out), *TOY, *paper_unless_named(extra), *extra]
    )


def table2_explore_config(out: Path, models: Path, monkeypatch, *extra: str, methods: str = "none"):
    """The ExploreConfig that `affordhub experiment table2 --budget toy --methods METHODS EXTRA` hands to its first
    method's exploration (stopped there, so nothing explores)."""
    import affordhub.exploration.loop as loop

    configs = []

    class Stop(Exception):
        pass

    def fake_explore(config, *args, **kwargs):
        configs.append(config)
        raise Stop

    monkeypatch.setattr(loop, "explore", fake_explore)
    args = ["experiment", "table2", "--out", str(out), "--budget", "toy", "--model", str(models / "ours")]
    with pytest.raises(Stop):
        cli_main([*args, "--methods", methods, "--workers", "1", "--no-progress", *paper_unless_named(extra), *extra])
    (config,) = configs
    return config


@pytest.mark.parametrize("method", ["ours", "cvae", "pix2pix", "oracle", "none", "curiosity"])
def test_every_method_explores_and_trains_through_the_cli(method, models, tmp_path, capsys):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    goals = f"{method}:{models / method}" if method in ("ours", "cvae", "pix2pix") else method
    assert run_explore(tmp_path / "run", goals, models) == 0
    assert "policy folder" in capsys.readouterr().out
    history = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [row["episodes"] for row in history] == [2, 4] and all(np.isfinite(row["bc_loss"]) for row in history)
    dataset = LeRobotDataset("local/run", root=tmp_path / "run" / "dataset")
    assert dataset.num_episodes == 4 and dataset.num_frames == 4 * 4  # 3 actions + the retreated final frame
    item = dataset[0]
    assert item["observation.goal_image"].shape == item["observation.image"].shape == (3, 32, 32)
    provenance = [
        json.loads(line)
        for line in (tmp_path / "run" / "dataset" / "meta" / "provenance.jsonl").read_text().splitlines()
    ]
    assert [p["method"] for p in provenance] == [method] * 4 and provenance[0]["goal_sampler"]["type"] == method
    if method in ("ours", "cvae", "pix2pix"):
        assert provenance[0]["goal_sampler"]["source"] == str(models / method)
    policy = AffordancePolicy.from_pretrained(tmp_path / "run" / "policy")
    assert policy.config.stage == "action"
    card = (tmp_path / "run" / "policy" / "README.md").read_text()
    assert "## Exploration" in card and "4 exploration episodes" in card


def test_bad_explore_requests_are_one_line_errors(models, tmp_path, capsys):
    assert (
        cli_main(
            ["explore", "--goals", "dreams", "--encoder", str(models / "ours"), "--out", str(tmp_path / "a"), *TOY]
        )
        == 2
    )
    assert "the method must be one of" in capsys.readouterr().err
    assert (
        cli_main(["explore", "--goals", "cvae", "--encoder", str(models / "ours"), "--out", str(tmp_path / "a"), *TOY])
        == 2
    )
    assert "needs a goal model" in capsys.readouterr().err
    assert cli_main(["explore", "--goals", "oracle", "--out", str(tmp_path / "a"), *TOY]) == 2
    assert "pass --encoder" in capsys.readouterr().err
    assert run_explore(tmp_path / "b", "none", models, "--no-dataset") == 0
    assert run_explore(tmp_path / "b", "none", models, "--no-dataset") == 2
    assert "pass --resume" in capsys.readouterr().err
    assert run_explore(tmp_path / "b", "none", models, "--no-dataset", "--resume", "--noise-std", "0.1") == 2
    assert "different noise_std" in capsys.readouterr().err
    assert run_explore(tmp_path / "b", "none", models, "--no-dataset", "--resume", "--head", "keypoint") == 2
    assert "different head" in capsys.readouterr().err
    run_json = tmp_path / "b" / "run.json"  # a run from before the head option trained the paper's head
    run_json.write_text(json.dumps({k: v for k, v in json.loads(run_json.read_text()).items() if k != "head"}))
    assert run_explore(tmp_path / "b", "none", models, "--no-dataset", "--resume") == 0


def test_an_explored_ensemble_policy_folder_loads_as_the_ensemble(models, tmp_path, monkeypatch, capsys):
    """`explore --ensemble 2` trains and saves both members (the folder loads as the same ensemble, its card and
    run.json say so); table2 hands the option to every method; an ensemble of another head is a one-line error."""
    from safetensors.torch import load_file

    from affordhub.policies.affordance.keypoint_head import StateKeypointEnsemble

    head = ["--head", "keypoint_state", "--action-chunk", "2"]
    assert run_explore(tmp_path / "run", "oracle", models, "--no-dataset", *head, "--ensemble", "2") == 0
    policy = AffordancePolicy.from_pretrained(tmp_path / "run" / "policy")
    assert isinstance(policy.action_head, StateKeypointEnsemble) and policy.config.action_ensemble == 2
    trained = load_file(tmp_path / "run" / "state" / "action_head.safetensors")
    assert {k.split(".")[1] for k in trained} == {"0", "1"}
    assert all(torch.equal(policy.action_head.state_dict()[k], v) for k, v in trained.items())
    assert json.loads((tmp_path / "run" / "run.json").read_text())["action_ensemble"] == 2
    assert "an ensemble of 2 such heads" in (tmp_path / "run" / "policy" / "README.md").read_text()
    assert run_explore(tmp_path / "bad", "oracle", models, "--no-dataset", "--ensemble", "2") == 2
    assert "action_ensemble must be 1, or 2 .. 64 with head keypoint_state; got 2" in capsys.readouterr().err
    config = table2_explore_config(tmp_path / "t2", models, monkeypatch, *head, "--ensemble", "3")
    assert config.action_ensemble == 3


def run_files(run: Path) -> dict[str, bytes]:
    """The buffer and the policy weights of a run: what must be identical."""
    files = sorted((run / "episodes").glob("*.npz")) + [run / "policy" / "model.safetensors", run / "metrics.jsonl"]
    return {p.name: p.read_bytes() for p in files}


@pytest.mark.parametrize("head", ["mlp", "keypoint", "keypoint_state", "spatial"])
def test_results_do_not_depend_on_workers(models, tmp_path, head):
    assert run_explore(tmp_path / "one", "oracle", models, "--no-dataset", "--head", head) == 0
    assert run_explore(tmp_path / "two", "oracle", models, "--no-dataset", "--workers", "2", "--head", head) == 0
    assert run_files(tmp_path / "one") == run_files(tmp_path / "two")


@pytest.mark.parametrize(
    "head, workers",
    [("mlp", 1), ("keypoint_state", 1), ("spatial", 1), pytest.param("mlp", 2, marks=pytest.mark.slow)],
)
def test_sigkill_then_resume_gives_the_uninterrupted_run(models, tmp_path, head, workers):
    args = [
        "--learner",
        "paper",
        "--workers",
        str(workers),
        "--head",
        head,
        "--goals",
        "curiosity",
        "--encoder",
        str(models / "ours"),
        "--episodes",
        "8",
        "--episode-steps",
        "3",
        "--episodes-per-round",
        "2",
        "--updates-per-round",
        "3",
        "--batch-size",
        "8",
        "--no-progress",
        "--no-dataset",
    ]
    assert cli_main(["explore", "--out", str(tmp_path / "whole"), *args]) == 0
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1]), "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "affordhub.cli", "explore", "--out", str(tmp_path / "killed"), *args]
    process = subprocess.Popen(
        command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.time() + 300
    while time.time() < deadline and len(list((tmp_path / "killed" / "episodes").glob("*.npz"))) < 3:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)  # the run and its workers
    process.wait()
    assert not (tmp_path / "killed" / "policy").exists()
    assert cli_main(["explore", "--out", str(tmp_path / "killed"), *args, "--resume"]) == 0
    assert run_files(tmp_path / "killed") == run_files(tmp_path / "whole")


ROUNDS_OF_THREE = ["--no-dataset", "--episodes", "6", "--episodes-per-round", "3"]


@pytest.fixture(scope="module")
def vivid_ours(tmp_path_factory):
    """A tiny affordance policy whose decoder draws each code grid in saturated colours, so that goals sampled
    from other random streams are visibly other images (an untrained decoder draws every grid a flat grey)."""
    torch.manual_seed(1)
    policy = AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="prior", **TINY))
    with torch.no_grad():
        policy.vqvae.decoder.net[-1].weight.mul_(300)
    folder = tmp_path_factory.mktemp("vivid") / "ours"
    policy.save_pretrained(folder)
    return folder


def run_vivid(out: Path, model: Path, *extra: str) -> int:
    return cli_main(["explore", "--goals", f"ours:{model}", "--out", str(out), *TOY, *ROUNDS_OF_THREE, *extra])


def test_goal_model_goals_are_batched_per_round_and_do_not_depend_on_workers(vivid_ours, tmp_path):
    from affordhub.exploration.rollout import goal_generator
    from affordhub.goals import load_goal_sampler
    from affordhub.utils.images import to_float, to_uint8

    assert run_vivid(tmp_path / "one", vivid_ours) == 0
    assert run_vivid(tmp_path / "two", vivid_ours, "--workers", "2") == 0
    assert run_files(tmp_path / "one") == run_files(tmp_path / "two")
    episodes = [EpisodeRecord.load(path) for path in sorted((tmp_path / "one" / "episodes").glob("*.npz"))]
    for a in range(6):  # six visibly different goals
        for b in range(a):
            changed = np.abs(episodes[a].goal_image.astype(int) - episodes[b].goal_image).max(-1) > 64
            assert changed.sum() >= 10
    # each goal is its episode's first frame sampled alone with the episode's own generator
    sampler = load_goal_sampler(vivid_ours)
    for episode in episodes:
        alone = sampler.sample_goals(to_float(episode.frames[:1]), 1, generator=goal_generator(0, episode.index))
        assert np.abs(to_uint8(alone[0, 0]).astype(int) - episode.goal_image).max() <= 1


def test_curiosity_with_workers_reads_each_rounds_head_and_icm_like_one_process(models, tmp_path):
    assert run_explore(tmp_path / "one", "curiosity", models, "--no-dataset") == 0
    assert run_explore(tmp_path / "two", "curiosity", models, "--no-dataset", "--workers", "2") == 0
    assert run_files(tmp_path / "one") == run_files(tmp_path / "two")
    assert not (tmp_path / "two" / "worker_weights").exists()  # the round weights' scratch folder is removed


class Killed(Exception):
    """Stands for a kill between two episode files."""


def test_a_run_killed_mid_round_resumes_to_the_same_goals(vivid_ours, tmp_path, monkeypatch):
    """Resuming round 1 with only its last episodes to explore still samples their goals with the whole round."""
    assert run_vivid(tmp_path / "whole", vivid_ours) == 0
    save, saved = EpisodeRecord.save, []

    def save_then_die(episode, path):
        if len(saved) == 4:  # round 0 and episode 3 of round 1 are on disk
            raise Killed
        saved.append(episode.index)
        save(episode, path)

    monkeypatch.setattr(EpisodeRecord, "save", save_then_die)
    with pytest.raises(Killed):
        run_vivid(tmp_path / "killed", vivid_ours)
    monkeypatch.setattr(EpisodeRecord, "save", save)
    assert saved == [0, 1, 2, 3]
    assert run_vivid(tmp_path / "killed", vivid_ours, "--resume") == 0
    assert run_files(tmp_path / "killed") == run_files(tmp_path / "whole")


def test_a_run_killed_right_after_a_round_keeps_that_rounds_snapshot(models, tmp_path, monkeypatch):
    """Killed once round 0's state is saved, the resumed run skips round 0: its snapshot must already be there."""
    import affordhub.exploration.loop as loop

    save_state = loop._save_state

    def save_state_then_die(out, round_index, *rest):
        save_state(out, round_index, *rest)
        raise Killed

    monkeypatch.setattr(loop, "_save_state", save_state_then_die)
    with pytest.raises(Killed):
        run_explore(tmp_path / "killed", "none", models, "--snapshots", "2")
    monkeypatch.setattr(loop, "_save_state", save_state)
    assert run_explore(tmp_path / "killed", "none", models, "--snapshots", "2", "--resume") == 0
    assert (tmp_path / "killed" / "snapshots" / "episodes_000002" / "config.json").is_file()


@pytest.mark.parametrize("head", ["mlp", "keypoint", "keypoint_state", "spatial"])
def test_trained_policy_folder_round_trips_and_runs_under_lerobot_eval(models, tmp_path, head):
    from lerobot.configs.default import EvalConfig
    from lerobot.configs.eval import EvalPipelineConfig
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.scripts.lerobot_eval import eval_main
    from safetensors.torch import load_file

    from affordhub.evaluation.lerobot_env import AffordhubEnvConfig

    assert run_explore(tmp_path / "run", "oracle", models, "--no-dataset", "--head", head) == 0
    directory = tmp_path / "run" / "policy"
    policy = AffordancePolicy.from_pretrained(directory)
    assert policy.config.action_head_type == head
    assert json.loads((tmp_path / "run" / "run.json").read_text())["head"] == head
    trained = load_file(tmp_path / "run" / "state" / "action_head.safetensors")
    assert all(torch.equal(policy.action_head.state_dict()[k], v) for k, v in trained.items())
    from affordhub.evaluation.policies import PretrainedPolicy

    adapter = PretrainedPolicy(directory)  # what `affordhub eval` runs: the env's images reach the head
    expected_sources = {"observation.image": "pixels", "observation.goal_image": "goal_image"}
    if head in ("keypoint_state", "spatial"):  # the hand's state reaches the head through observation.state
        expected_sources["observation.state"] = "agent_pos"
    assert adapter.match.sources == expected_sources
    observation = {
        "pixels": np.zeros((32, 32, 3), np.uint8),
        "goal_image": np.full((32, 32, 3), 200, np.uint8),
        "agent_pos": np.zeros(4, np.float32),
    }
    assert adapter.act(observation, "push").shape == (4,)
    metadata = json.loads((directory / "training_metadata.json").read_text())
    assert metadata["exploration"]["method"] == "oracle" and metadata["exploration"]["episodes"] == 4
    assert metadata["exploration"]["head"] == head
    assert f"action head `{head}`" in (directory / "README.md").read_text()

    policy_cfg = PreTrainedConfig.from_pretrained(directory)
    policy_cfg.pretrained_path = directory
    cfg = EvalPipelineConfig(
        env=AffordhubEnvConfig(task="push", image_size=32),
        eval=EvalConfig(n_episodes=1, batch_size=1, use_async_envs=False),
        policy=policy_cfg,
        output_dir=tmp_path / "eval",
        seed=0,
    )
    cfg.policy.device = "cpu"
    eval_main(cfg)
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["per_group"]["push"]["n_episodes"] == 2


def test_table2_resumes_with_the_settings_it_was_started_with(models, tmp_path, monkeypatch):
    """A resume with the same options passes the settings check, whatever options `explore` gained since (their
    defaults fill in only the options table2 records)."""
    first = table2_explore_config(tmp_path / "t2", models, monkeypatch, "--noise-std", "0.3")
    again = table2_explore_config(tmp_path / "t2", models, monkeypatch, "--noise-std", "0.3", "--resume")
    assert again == first


def test_learner_options_refuse_an_unknown_head():
    from affordhub.exploration.options import LearnerOptions

    with pytest.raises(ValueError, match="head must be one of mlp, keypoint, keypoint_state, spatial, got 'cnn'"):
        LearnerOptions(head="cnn")


def test_table2_resizes_every_methods_exploration_and_records_it(models, tmp_path, monkeypatch, capsys):
    from affordhub.experiments.table2 import BUDGETS

    toy = BUDGETS["toy"]
    default = table2_explore_config(tmp_path / "default", models, monkeypatch)
    assert (default.episodes, default.episodes_per_round, default.updates_per_round) == (
        toy.explore_episodes,
        toy.episodes_per_round,
        toy.updates_per_round,
    )
    resized = ("--episodes", "6", "--episodes-per-round", "3", "--updates-per-round", "5")
    config = table2_explore_config(tmp_path / "t2", models, monkeypatch, *resized)
    assert (config.episodes, config.episodes_per_round, config.updates_per_round) == (6, 3, 5)
    settings = json.loads((tmp_path / "t2" / "table2_state.json").read_text())["stages"]["settings"]
    assert settings["budget"]["name"] == "toy, exploration resized"
    assert settings["budget"]["explore_episodes"] == 6
    # a resume with other sizes is refused, not mixed into the same table
    args = ["experiment", "table2", "--out", str(tmp_path / "t2"), "--budget", "toy", "--model", str(models / "ours")]
    code = cli_main([*args, "--methods", "none", "--resume", "--episodes", "8", "--no-progress"])
    assert code != 0 and "was started with other settings" in capsys.readouterr().err


def test_table2_at_toy_size_writes_the_table_its_json_curves_each_policys_row_and_datasets(tmp_path):
    out, encoder = tmp_path / "t2", tmp_path / "encoder"  # the simulator renders 64 px: a tiny 64-px encoder
    torch.manual_seed(0)
    config = AffordanceConfig.from_preset("small", device="cpu", stage="prior", **{**TINY, "image_size": 64})
    AffordancePolicy(config).save_pretrained(encoder)
    options = ["--methods", "oracle,none", "--workers", "1", "--episodes", "4", "--episodes-per-round", "2"]
    args = ["experiment", "table2", "--budget", "toy", "--model", str(encoder), *options, "--no-progress"]
    assert cli_main([*args, "--out", str(out)]) == 0
    document = json.loads((out / "table2.json").read_text())
    assert list(document["rows"]) == ["oracle", "none", "scripted", "random"]
    scripted = document["rows"]["scripted"]["overall"]
    assert (scripted["successes"], scripted["episodes"], scripted["pc_success"]) == (6, 6, 100.0)
    assert document["budget"]["curve_points"] == [2] and list(document["learning_curves"]["oracle"]) == ["2", "4"]
    table = (out / "table2.md").read_text()
    assert "Budget `toy, exploration resized`: 4 exploration episodes x 3 position-mode actions" in table
    rows = [line.split(" | ")[0] for line in table.splitlines() if line.startswith("| ") and "%" in line]
    assert rows[:4] == ["| oracle goals", "| no goals", "| scripted expert (reference)", "| random actions (reference)"]
    assert "| scripted expert (reference) | 100% [34, 100] (2/2) |" in table
    assert (out / "learning_curves.png").stat().st_size > 0
    for method in ("oracle", "none"):
        metadata = json.loads(
            (out / "runs" / f"explore_{method}_seed0" / "policy" / "training_metadata.json").read_text()
        )
        assert metadata["exploration"]["budget"] == "toy, exploration resized"
        row = document["rows"][method]["overall"]
        assert metadata["exploration"]["table2_row"]["overall"] == f"{row['pc_success']:.0f}%"
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/oracle", root=out / "runs" / "explore_oracle_seed0" / "dataset")
    assert dataset.num_episodes == 4 and document["datasets"]["oracle_seed0"] == str(dataset.root)
    assert "Exploration datasets (LeRobot v3): `runs/explore_<method>_seed<seed>/dataset`." in table

    # --no-datasets leaves out the exports and nothing else
    bare = tmp_path / "no_datasets"
    assert cli_main([*args, "--out", str(bare), "--no-datasets"]) == 0
    without = json.loads((bare / "table2.json").read_text())
    assert without["rows"] == document["rows"]
    assert without["exploration_statistics"] == document["exploration_statistics"]
    assert without["datasets"] == {"oracle_seed0": None, "none_seed0": None}
    assert not any((bare / "runs").glob("explore_*/dataset"))
    assert "Exploration datasets: not written (`--no-datasets`)" in (bare / "table2.md").read_text()


def test_resized_exploration_keeps_the_learning_curve_shares_on_round_boundaries():
    from affordhub.experiments.table2 import BUDGETS, ExperimentError, resize_exploration

    full = resize_exploration(BUDGETS["full"], episodes=2400, episodes_per_round=300, updates_per_round=300)
    assert (full.explore_episodes, full.episodes_per_round, full.updates_per_round) == (2400, 300, 300)
    assert full.curve_points == (600, 1200, 1800) and full.seeds == 3 and full.eval_episodes_per_goal == 25
    assert resize_exploration(BUDGETS["small"], episodes=100, episodes_per_round=30).curve_points == (60,)
    assert resize_exploration(BUDGETS["small"], updates_per_round=7).curve_points == (20,)
    assert resize_exploration(BUDGETS["full"]) is BUDGETS["full"]
    with pytest.raises(ExperimentError, match="--episodes-per-round"):
        resize_exploration(BUDGETS["full"], episodes_per_round=0)


def evaluation_summary(push: int, pick_place: int, stack: int, per_task: int = 50) -> dict:
    """A per-seed evaluation summary in `evaluate_position_mode`'s form."""

    def entry(successes, trials):
        return {"successes": successes, "episodes": trials, "pc_success": 100 * successes / trials}

    tasks = {"push": push, "pick_place": pick_place, "stack": stack}
    return {
        "tasks": {task: entry(n, per_task) for task, n in tasks.items()},
        "overall": entry(sum(tasks.values()), 3 * per_task),
    }


def test_table2_rows_are_the_mean_over_seeds_with_a_t_interval_and_wilson_for_one_seed():
    from affordhub.experiments.table2 import success_table, summarize_over_seeds

    three = summarize_over_seeds(
        [evaluation_summary(10, 0, 1), evaluation_summary(15, 0, 2), evaluation_summary(20, 0, 3)]
    )
    assert three["push"]["per_seed"] == [20.0, 30.0, 40.0] and three["push"]["pc_success"] == pytest.approx(30.0)
    half = 4.303 * 10.0 / 3**0.5  # t(0.975, 2 dof) * sd / sqrt(3)
    assert three["push"]["ci95"] == pytest.approx([30.0 - half, 30.0 + half])
    assert three["pick_place"]["ci95"] == [0.0, 0.0]  # no spread over seeds, no interval
    assert (three["overall"]["successes"], three["overall"]["episodes"]) == (51, 450)
    one = summarize_over_seeds([evaluation_summary(0, 0, 0)])
    assert one["push"]["ci95"][0] == 0.0 and one["push"]["ci95"][1] == pytest.approx(7.13, abs=0.01)  # Wilson 0/50
    lines = success_table({"ours": three, "random": one}, ["ours", "random"])
    assert lines[0] == "| Method | Pushing | Pick and Place | Stacking | Overall |"
    assert (
        lines[2]
        == "| ours (affordance model) | 30% [5, 55] (45/150) | 0% [0, 0] (0/150) | 4% [0, 9] (6/150) | 11% [1, 21] (51/450) |"
    )
    assert lines[3].startswith("| random actions (reference) | 0% [0, 7] (0/50) |")


@pytest.mark.parametrize("text", ['{"method": "none", "encoder"', "[1, 2]"])
def test_a_damaged_run_file_is_refused_by_name(tmp_path, text):
    from affordhub.exploration.loop import ExploreError, _prepare_run_dir
    from affordhub.exploration.rollout import ExploreConfig

    (tmp_path / "run.json").write_text(text)
    with pytest.raises(ExploreError, match=r"run\.json: not a valid exploration run configuration"):
        _prepare_run_dir(tmp_path, ExploreConfig(method="none", encoder="x"), resume=True)
