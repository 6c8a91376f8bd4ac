"""Evaluating `from_pretrained` LeRobot policies: processors, device override, feature checks, load errors.

`EvalProbe` is a minimal LeRobot policy type defined here (config + policy in one module, so
`get_policy_class` finds it): a constant action in normalized space plus seeded noise, read through the
saved LeRobot pre/post-processors. Workers import this module again through the spec's config module.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.optim import AdamWConfig
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.processor import make_default_pre_post_processors
from test_eval_fakes import FakeSuite

from affordhub.evaluation import PolicyLoadError, evaluate, parse_policy_spec
from affordhub.evaluation.policies import PretrainedPolicy, match_policy_features

IMAGE = 32
ACTION_MEAN, ACTION_STD, RAW_ACTION = 0.1, 2.0, 0.25  # the env must receive 0.25 * 2 + 0.1 = 0.6


@PreTrainedConfig.register_subclass("eval_probe")
@dataclass
class EvalProbeConfig(PreTrainedConfig):
    noise: float = 0.0
    normalization_mapping: dict = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,
        }
    )

    @property
    def observation_delta_indices(self):
        return None

    @property
    def action_delta_indices(self):
        return None

    @property
    def reward_delta_indices(self):
        return None

    def get_optimizer_preset(self):
        return AdamWConfig(lr=1e-3)

    def get_scheduler_preset(self):
        return None

    def validate_features(self) -> None:
        pass


class EvalProbePolicy(PreTrainedPolicy):
    config_class = EvalProbeConfig
    name = "eval_probe"

    def __init__(self, config: EvalProbeConfig, **kwargs):
        super().__init__(config)
        self.bias = torch.nn.Parameter(torch.zeros(4))

    def get_optim_params(self):
        return self.parameters()

    def reset(self):
        pass

    def forward(self, batch):
        raise NotImplementedError

    def predict_action_chunk(self, batch):
        return self.select_action(batch)[:, None]

    def select_action(self, batch):
        # Touch every input so a wrong key or layout fails here.
        assert batch["observation.image"].shape[1:] == batch["observation.goal_image"].shape[1:] == (3, IMAGE, IMAGE)
        assert batch["observation.image"].max() <= 1.0
        batch_size = batch["observation.state"].shape[0]
        return self.bias.expand(batch_size, 4) + self.config.noise * torch.rand(batch_size, 4)


def _features(state_shape=(4,), action_shape=(4,)):
    return {
        "observation.image": PolicyFeature(FeatureType.VISUAL, (3, IMAGE, IMAGE)),
        "observation.goal_image": PolicyFeature(FeatureType.VISUAL, (3, IMAGE, IMAGE)),
        "observation.state": PolicyFeature(FeatureType.STATE, state_shape),
    }, {"action": PolicyFeature(FeatureType.ACTION, action_shape)}


def save_probe(directory: Path, noise: float = 0.0, state_shape=(4,)) -> Path:
    inputs, outputs = _features(state_shape)
    config = EvalProbeConfig(
        input_features=inputs, output_features=outputs, noise=noise, device="cpu", push_to_hub=False
    )
    policy = EvalProbePolicy(config)
    with torch.no_grad():
        policy.bias.fill_(RAW_ACTION)
    stats = {
        "observation.state": {"mean": torch.zeros(state_shape), "std": torch.ones(state_shape)},
        "action": {"mean": torch.full((4,), ACTION_MEAN), "std": torch.full((4,), ACTION_STD)},
    }
    pre, post = make_default_pre_post_processors(config, stats)
    for obj in (policy, pre, post):
        obj.save_pretrained(directory)
    # As if trained on a GPU: evaluation must override the saved device to run on this CPU machine.
    pre_json = directory / "policy_preprocessor.json"
    saved = json.loads(pre_json.read_text())
    for step in saved["steps"]:
        if step.get("registry_name") == "device_processor":
            step["config"]["device"] = "cuda"
    pre_json.write_text(json.dumps(saved))
    return directory


def _obs():
    rng = np.random.default_rng(0)
    return {
        "pixels": rng.integers(0, 255, (IMAGE, IMAGE, 3), dtype=np.uint8),
        "goal_image": rng.integers(0, 255, (IMAGE, IMAGE, 3), dtype=np.uint8),
        "agent_pos": np.zeros(4, np.float32),
    }


def test_pretrained_policy_runs_through_its_saved_processors(tmp_path):
    directory = save_probe(tmp_path / "probe")
    spec = parse_policy_spec(str(directory))
    assert spec.kind == "pretrained" and spec.image_size == IMAGE and spec.label == "probe"
    policy = PretrainedPolicy(directory, "cpu")
    policy.reset(None, seed=0)
    np.testing.assert_allclose(policy.act(_obs(), "push"), RAW_ACTION * ACTION_STD + ACTION_MEAN, rtol=1e-6)


def test_pretrained_policy_evaluation_is_seeded_and_worker_independent(tmp_path):
    directory = save_probe(tmp_path / "probe", noise=0.5)
    kw = {"episodes": 1, "seed": 3, "videos": 0, "progress": False, "suite": FakeSuite()}
    one = evaluate(str(directory), ["push", "pick_place"], workers=1, out=tmp_path / "one", **kw)
    two = evaluate(str(directory), ["push", "pick_place"], workers=2, out=tmp_path / "two", **kw)
    assert not any(e.error for e in one.episodes + two.episodes)
    assert [vars(e) for e in one.episodes] == [vars(e) for e in two.episodes]
    assert len({e.sum_reward for e in one.episodes}) == len(one.episodes)  # noise differs per episode seed
    info = json.loads(one.eval_info_path.read_text())
    assert info["policy_kind"] == "pretrained" and info["config"]["image_size"] == IMAGE


def test_features_that_do_not_fit_the_env_are_refused(tmp_path):
    with pytest.raises(PolicyLoadError, match=r"state feature 'observation.state' has shape \(7,\)"):
        parse_policy_spec(str(save_probe(tmp_path / "seven", state_shape=(7,))))
    inputs, outputs = _features(action_shape=(7,))
    with pytest.raises(PolicyLoadError, match="4-D action"):
        match_policy_features(inputs, outputs, "x")
    inputs["observation.environment_state"] = PolicyFeature(FeatureType.ENV, (10,))
    with pytest.raises(PolicyLoadError, match="environment_state"):
        match_policy_features(inputs, _features()[1], "x")


def test_unloadable_policies_fail_fast_with_the_file_named(tmp_path):
    with pytest.raises(PolicyLoadError, match="not a local directory"):
        parse_policy_spec(str(tmp_path / "missing"))
    with pytest.raises(PolicyLoadError, match="not a local directory"):
        parse_policy_spec("nobody/no-such-policy")  # HF_HUB_OFFLINE=1 and not cached
    (tmp_path / "empty").mkdir()
    with pytest.raises(PolicyLoadError, match="no config.json"):
        parse_policy_spec(str(tmp_path / "empty"))
    broken = save_probe(tmp_path / "broken")
    (broken / "model.safetensors").write_bytes(b"not safetensors")
    with pytest.raises(PolicyLoadError, match="cannot load the 'eval_probe' policy weights"):
        evaluate(str(broken), ["push"], 1, 0, 1, tmp_path / "out", progress=False, suite=FakeSuite())
    assert not (tmp_path / "out").exists()  # nothing half-written
