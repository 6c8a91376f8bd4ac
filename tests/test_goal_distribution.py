"""Where goals put objects, against the held-out pairs (`affordhub.metrics.distribution`), and the random-translation
control (`affordhub.goals.random_translation`): known answers on real simulator scenes."""

import json
import math

import numpy as np
import pytest
import torch

from affordhub.cli import main as cli_main
from affordhub.goals import GoalSamplerError, RandomTranslationSampler, load_goal_sampler
from affordhub.metrics import make_scenes
from affordhub.metrics.distribution import energy_distance, held_out_move_bits, move_features, per_object_rates
from affordhub.metrics.evaluate import PAIRS_ROW, SamplingOptions, evaluate_goals, pair_readbacks, sample_scene_goals
from affordhub.metrics.goal_quality import GoalReadback
from affordhub.metrics.segmentation import rendered_palette, segment
from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy
from affordhub.utils.images import to_float, to_uint8


@pytest.fixture(scope="module")
def scenes():
    return make_scenes(4, seed=7, bank_size=2)


class RealGoalSampler:
    """Returns each scene's real goal (the held-out pair) as every one of its goals."""

    image_size = 64

    def __init__(self, scenes):
        self.goals = {s.image.tobytes(): s.real_goal for s in scenes}

    def sample_goals(self, images, num_samples=8, temperature=1.0, generator=None):
        real = [self.goals[image.tobytes()] for image in to_uint8(images)]
        return to_float(np.stack([np.repeat(goal[None], num_samples, 0) for goal in real]))


class CopySampler:
    image_size = 64

    def sample_goals(self, images, num_samples=8, temperature=1.0, generator=None):
        return images[:, None].repeat(1, num_samples, 1, 1, 1)


def _row(sampler, scenes, samples=3, seed=0):
    goals = sample_scene_goals(sampler, scenes, SamplingOptions(num_samples=samples, seed=seed))
    return evaluate_goals(scenes, goals, pair_readbacks(scenes))[0], goals


def test_energy_distance_known_answers():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3))
    assert energy_distance(x, x) == 0.0
    assert energy_distance(np.repeat(x, 4, 0), x) == pytest.approx(0.0, abs=1e-12)  # same empirical distribution
    shifted = energy_distance(x, x + [3.0, 0, 0])
    assert shifted == pytest.approx(energy_distance(x + [3.0, 0, 0], x)) and shifted > 1.0
    assert energy_distance(x, x + [1.0, 0, 0]) < shifted  # grows with the shift
    assert energy_distance(x[:0], x) is None


def test_per_object_rates_count_kept_and_moved():
    moved_red = GoalReadback(2, 2, 0, 1, 0, 0.05, ("red", "blue"), ("red", "blue"), "red", (0.05, 0.0), 0.1)
    lost_blue = GoalReadback(2, 1, 0, 0, 0, 0.0, ("red", "blue"), ("red",), "red", (0.0, 0.0), 0.1)
    rates = per_object_rates([moved_red, lost_blue])
    assert rates["red"] == {"goals": 2, "kept": 1.0, "moved": 0.5}
    assert rates["blue"] == {"goals": 2, "kept": 0.5, "moved": 0.0}
    assert move_features([moved_red]).tolist() == [[5.0, 0.0, 10.0]]


def test_the_real_goals_score_zero_distance_and_the_pairs_shares(scenes):
    row, _ = _row(RealGoalSampler(scenes), scenes)
    pairs = evaluate_goals(scenes, np.stack([s.real_goal[None] for s in scenes]), pair_readbacks(scenes))[0]
    assert row["move_energy_cm"] == pytest.approx(0.0, abs=1e-9) and pairs["move_energy_cm"] == pytest.approx(0.0)
    for key in ("stack_rate", "push_rate", "change_rate", "objects_present"):
        assert row[key] == pytest.approx(pairs[key])
    for color, rates in pairs["per_object"].items():  # three goals per scene, each the pair's
        assert row["per_object"][color] == {**rates, "goals": 3 * rates["goals"]}
    assert pairs["change_rate"] == 1.0 and pairs["unreadable_moves"] == 0.0


def test_a_copy_changes_nothing_and_is_far_from_the_pairs(scenes):
    row, _ = _row(CopySampler(), scenes)
    assert row["change_rate"] == 0.0 and row["push_rate"] == 0.0 and row["stack_rate"] == 0.0
    assert row["move_energy_cm"] > 1.0  # the pairs move objects by centimetres
    assert all(rates["moved"] == 0.0 and rates["kept"] == 1.0 for rates in row["per_object"].values())


def test_random_translation_moves_one_object_and_keeps_the_scene(scenes):
    sampler = load_goal_sampler("written:random-translation")
    assert isinstance(sampler, RandomTranslationSampler) and sampler.image_size == 64
    row, goals = _row(sampler, scenes, samples=6, seed=1)
    again = sample_scene_goals(sampler, scenes, SamplingOptions(num_samples=6, seed=1))
    assert np.array_equal(goals, again)
    assert not np.array_equal(goals, sample_scene_goals(sampler, scenes, SamplingOptions(num_samples=6, seed=2)))
    assert row["change_rate"] >= 0.8 and row["objects_present"] >= 0.9 and row["goals_inventing"] <= 0.05
    palette = rendered_palette(64)
    for scene, scene_goals in zip(scenes, goals):
        assert len(sampler.object_masks(scene.image)) == len(scene.colors)
        for goal in scene_goals:  # one object moved: what changed shows one object colour, or the table
            changed = (goal != scene.image).any(-1)
            assert len(set(segment(goal, palette)[changed].tolist()) - {-1}) <= 1
    moved = sum(rates["moved"] * rates["goals"] for rates in row["per_object"].values())
    assert moved == pytest.approx(row["goals"] * (row["push_rate"] + row["stack_rate"]), abs=2)
    assert held_out_move_bits(sampler, torch.zeros(1, 3, 64, 64), torch.zeros(1, 3, 64, 64)) == {}
    with pytest.raises(GoalSamplerError, match="no such written goal sampler"):
        load_goal_sampler("written:nothing")


def test_a_move_prior_scores_bits_per_move_on_the_pairs(scenes):
    torch.manual_seed(0)
    config = AffordanceConfig.from_preset(
        "small",
        device="cpu",
        stage="prior",
        vq_hidden_channels=16,
        vq_res_channels=8,
        codebook_size=32,
        codebook_dim=8,
        prior_n_layer=1,
        prior_n_embd=32,
        prior_n_head=2,
        prior_ffn_dim=64,
        vq_local_codes=True,
        prior_plan_cells=3,
        prior_move_radius=2,
    )
    policy = AffordancePolicy(config).eval()
    current = to_float(np.stack([s.image for s in scenes]))
    bits = held_out_move_bits(policy, current, to_float(np.stack([s.real_goal for s in scenes])))
    assert bits["uniform_move_bits"] == pytest.approx(math.log2(25))
    assert abs(bits["move_bits"] - bits["uniform_move_bits"]) < 1.0  # an untrained head is near uniform
    assert bits["plan_bits"] > 0


def test_metrics_cli_scores_the_written_control(tmp_path):
    out = tmp_path / "metrics"
    args = ["metrics", "--model", "random=written:random-translation", "--scenes", "2", "--samples", "2"]
    assert cli_main([*args, "--out", str(out)]) == 0
    report = json.loads((out / "metrics.json").read_text())
    assert report["rows"][PAIRS_ROW]["move_energy_cm"] == pytest.approx(0.0)
    assert report["rows"]["random"]["move_energy_cm"] > 0 and "move_bits" not in report["rows"]["random"]
    text = (out / "metrics.md").read_text()
    assert "| random |" in text and "kept / moved" in text and "energy distance" in text
