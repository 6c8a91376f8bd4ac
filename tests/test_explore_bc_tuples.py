"""BC tuples: all transitions (the paper's), only the contact ones (an action chunk that moved an object, from the
simulator's recorded object positions) or only the starts of the waypoint chunks, recorded and checked on resume,
the same for every row of `table2`."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from test_exploration import TINY, models, run_explore, synthetic_episode, table2_explore_config  # noqa: F401

from affordhub.exploration.buffer import EpisodeRecord
from affordhub.exploration.learner import BehaviourCloning
from affordhub.exploration.relabel import contact_transitions, sample_relabelled, waypoint_chunk_transitions
from affordhub.exploration.rollout import ExploreConfig
from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy

STEPS = 8


def positions_with_moves(moves: dict[int, float], steps: int = STEPS) -> np.ndarray:
    """(T+2, 2, 3) object centres: object 1 moves by `moves[j]` metres along x during action j (0-based)."""
    positions = np.zeros((steps + 2, 2, 3))
    positions[:, 0] = [0.5, 0.0, 0.02]
    for j in range(steps):
        positions[j + 1] = positions[j]
        positions[j + 1, 1, 0] += moves.get(j, 0.0)
    positions[steps + 1] = positions[steps]
    positions[steps + 1, 0, 0] += 0.05  # the retreat knocks object 0: not a policy action
    return positions


def test_the_contact_mask_picks_exactly_the_chunks_that_moved_an_object():
    positions = positions_with_moves({1: 0.003, 5: 0.01})  # 3 mm at action 1 (below 5 mm), 1 cm at action 5
    assert contact_transitions(positions, 1, 0.005).nonzero()[0].tolist() == [5]
    assert contact_transitions(positions, 3, 0.005).nonzero()[0].tolist() == [3, 4, 5]  # chunks holding action 5
    assert contact_transitions(positions, 3, 0.005, window=2).nonzero()[0].tolist() == [1, 2, 3, 4, 5]
    assert contact_transitions(positions, 3, 0.002).nonzero()[0].tolist() == [0, 1, 3, 4, 5]
    # An object pushed and pushed back within a chunk moved during it; the last chunk is cut at the episode's end.
    there_and_back = positions_with_moves({6: 0.02, 7: -0.02})
    assert contact_transitions(there_and_back, 4, 0.005).nonzero()[0].tolist() == [3, 4, 5, 6, 7]
    assert not contact_transitions(positions_with_moves({}), 4, 0.005).any()  # only the retreat moved something
    with pytest.raises(ValueError, match="window >= 0"):
        contact_transitions(positions, 3, 0.005, window=-1)


def test_all_tuples_is_the_old_uniform_sampling():
    """The default draws exactly what the code before the option drew (values from that code, seed 3)."""
    generator = torch.Generator().manual_seed(3)
    episode, t, goal = sample_relabelled(torch.tensor([3, 5, 2]), 8, "final", generator)
    assert episode.tolist() == [1, 2, 1, 1, 0, 0, 0, 1] and t.tolist() == [3, 0, 4, 4, 0, 0, 0, 2]
    assert goal.tolist() == [5, 2, 5, 5, 3, 3, 3, 5]
    episode, t, goal = sample_relabelled(torch.tensor([3, 5, 2]), 8, "future", generator)
    assert episode.tolist() == [0, 2, 1, 0, 1, 2, 1, 2] and t.tolist() == [1, 1, 1, 1, 2, 1, 3, 1]
    assert goal.tolist() == [2, 2, 5, 3, 4, 2, 5, 2]


def contact_learner(bc_tuples: str, moves: list[dict[int, float]]) -> BehaviourCloning:
    policy = AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="action", **TINY))
    bc = BehaviourCloning(policy, lr=1e-3, batch_size=256, relabel="final", bc_tuples=bc_tuples, contact_window=1)
    rng = np.random.default_rng(0)
    for index, episode_moves in enumerate(moves):
        episode = synthetic_episode(index, STEPS, rng)
        episode.object_positions = positions_with_moves(episode_moves).astype(np.float32)
        bc.add(episode)
    return bc


def test_contact_tuples_are_the_only_ones_drawn_and_all_are_drawn_until_one_exists():
    bc = contact_learner("contact", [{}, {2: 0.01}, {}, {6: 0.02}])
    assert bc.selected_tuples == 4  # chunk 1: t = 2 and the approach t = 1; episode 3: t = 6, 5
    current, goal, target, _ = bc.relabelled_batch(torch.Generator().manual_seed(0))
    drawn = {(int(e), int(t)) for e, t in current[:, 0].tolist()}  # synthetic code grids say (episode, frame)
    assert drawn == {(1, 1), (1, 2), (3, 5), (3, 6)}
    assert (goal[:, 0, 1] == STEPS).all()  # still the final frame of the same episode
    assert torch.equal(goal[:, 0, 0], current[:, 0, 0])

    untouched = contact_learner("contact", [{}, {}])  # no contact yet: the paper's sampling over all tuples
    everything = contact_learner("all", [{}, {}])
    assert untouched.selected_tuples == 0
    for a, b in zip(
        untouched.relabelled_batch(torch.Generator().manual_seed(1)),
        everything.relabelled_batch(torch.Generator().manual_seed(1)),
        strict=True,
    ):
        assert torch.equal(a, b)


def test_waypoint_tuples_are_the_starts_of_the_waypoint_chunks_only():
    starts = [[0, "policy"], [2, "waypoint"], [4, "goal_push"], [6, "policy"]]
    assert waypoint_chunk_transitions(starts, STEPS).nonzero()[0].tolist() == [2, 4]
    for bad in (None, [[9, "waypoint"]], [["2", "waypoint"]], [[2]]):
        with pytest.raises(ValueError, match="chunk_starts"):
            waypoint_chunk_transitions(bad, STEPS)

    policy = AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="action", **TINY))
    bc = BehaviourCloning(policy, lr=1e-3, batch_size=256, relabel="final", bc_tuples="waypoint")
    rng = np.random.default_rng(0)
    for index, chunk_starts in enumerate([[[0, "policy"], [4, "policy"]], starts, [[0, "goal_push"]]]):
        episode = synthetic_episode(index, STEPS, rng)
        episode.metadata["chunk_starts"] = chunk_starts
        bc.add(episode)
    assert bc.selected_tuples == 3
    current, goal, _, _ = bc.relabelled_batch(torch.Generator().manual_seed(0))
    assert {(int(e), int(t)) for e, t in current[:, 0].tolist()} == {(1, 2), (1, 4), (2, 0)}
    assert (goal[:, 0, 1] == STEPS).all() and torch.equal(goal[:, 0, 0], current[:, 0, 0])
    with pytest.raises(ValueError, match="exploration episode 3: the episode records no chunk_starts"):
        bc.add(synthetic_episode(3, STEPS, rng))


def test_bc_tuple_options_are_checked():
    with pytest.raises(ValueError, match="bc_tuples must be one of all, contact, waypoint"):
        ExploreConfig(method="none", encoder="x", bc_tuples="touching")
    for value in (0.0, float("nan")):
        with pytest.raises(ValueError, match="contact_threshold must be a finite number > 0"):
            ExploreConfig(method="none", encoder="x", contact_threshold=value)
    with pytest.raises(ValueError, match="contact_window must be >= 0"):
        ExploreConfig(method="none", encoder="x", contact_window=-1)


def test_bc_tuples_are_recorded_and_a_resume_must_match(models, tmp_path, capsys):  # noqa: F811
    options = ["--no-dataset", "--head", "keypoint_state", "--action-chunk", "2", "--random-waypoint-prob", "1"]
    contact = ["--bc-tuples", "contact", "--contact-threshold", "0.001", "--contact-window", "2"]
    run = tmp_path / "run"
    assert run_explore(run, "none", models, *options, *contact) == 0
    saved = json.loads((run / "run.json").read_text())
    assert (saved["bc_tuples"], saved["contact_threshold"], saved["contact_window"]) == ("contact", 0.001, 2)
    history = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert all(isinstance(row["bc_contact_tuples"], int) for row in history)
    card = (run / "policy" / "README.md").read_text()
    assert "behaviour cloning only on\n  contact tuples" in card and "privileged" in card
    metadata = json.loads((run / "policy" / "training_metadata.json").read_text())["exploration"]
    assert (metadata["bc_tuples"], metadata["contact_threshold"], metadata["contact_window"]) == ("contact", 0.001, 2)
    assert run_explore(run, "none", models, *options, "--resume") == 2
    assert "different bc_tuples, contact_threshold, contact_window" in capsys.readouterr().err
    assert run_explore(run, "none", models, *options, *contact, "--resume") == 0

    old = tmp_path / "old"  # a run from before the option trained on all tuples
    assert run_explore(old, "none", models, "--no-dataset") == 0
    run_json = old / "run.json"
    before = ("bc_tuples", "contact_threshold", "contact_window")
    run_json.write_text(json.dumps({k: v for k, v in json.loads(run_json.read_text()).items() if k not in before}))
    assert run_explore(old, "none", models, "--no-dataset", "--resume") == 0
    assert "contact tuples" not in (old / "policy" / "README.md").read_text()
    assert "bc_contact_tuples" not in (old / "metrics.jsonl").read_text()
    assert run_explore(old, "none", models, "--no-dataset", "--bc-tuples", "contact", "--resume") == 2


def test_waypoint_tuples_through_the_cli(models, tmp_path, capsys):  # noqa: F811
    run = tmp_path / "run"
    options = ["--no-dataset", "--head", "keypoint_state", "--action-chunk", "2", "--random-waypoint-prob", "0.5"]
    assert run_explore(run, "none", models, *options, "--bc-tuples", "waypoint") == 0
    history = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    episodes = [EpisodeRecord.load(path) for path in sorted((run / "episodes").glob("*.npz"))]
    waypoint_chunks = sum(source == "waypoint" for e in episodes for _, source in e.metadata["chunk_starts"])
    assert waypoint_chunks > 0 and history[-1]["bc_waypoint_tuples"] == waypoint_chunks
    assert "only on the starts of\n  the waypoint chunks" in (run / "policy" / "README.md").read_text()

    broken = episodes[1]  # a replay-buffer file whose chunk record was tampered with: a clear error, nothing lost
    broken.metadata["chunk_starts"] = [["later", "waypoint"]]
    broken.save(run / "episodes" / "episode_000001.npz")
    assert run_explore(run, "none", models, *options, "--bc-tuples", "waypoint", "--resume") == 2
    assert "exploration episode 1: chunk_starts holds \"['later', 'waypoint']\"" in capsys.readouterr().err
    assert len(list((run / "episodes").glob("*.npz"))) == len(episodes)


def test_table2_gives_every_method_the_same_bc_tuples(models, tmp_path, monkeypatch):  # noqa: F811
    from affordhub.experiments.table2 import ExperimentError, Table2Options, run_table2

    out = tmp_path / "t2"
    config = table2_explore_config(
        out, models, monkeypatch, "--bc-tuples", "contact", "--contact-threshold", "0.01", "--contact-window", "4"
    )
    assert (config.bc_tuples, config.contact_threshold, config.contact_window) == ("contact", 0.01, 4)
    settings = json.loads((out / "table2_state.json").read_text())["stages"]["settings"]
    assert (settings["bc_tuples"], settings["contact_threshold"], settings["contact_window"]) == ("contact", 0.01, 4)
    with pytest.raises(ExperimentError, match="other settings"):  # a resume with all tuples
        run_table2(out, Table2Options(budget="toy", model=str(models / "ours"), methods="none", resume=True))
