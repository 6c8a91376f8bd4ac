"""Pre/post-processing pipelines of the `affordance` policy: LeRobot's default four steps plus frame pairs.

The pre-processor is rename -> batch -> **frame pairs** -> device -> normalize. The frame-pairs step is what lets
`lerobot-train` train every stage on a plain LeRobot dataset: lerobot loads the current frame and the goal
candidates the config's `observation_delta_indices` ask for (shape (B, 1 + K, 3, H, W)), and the step draws
each row's goal among them with the shared hindsight relabelling (`affordhub.data.relabel`), centre-crops and
resizes both to the model's size, and hands the policy `observation.image` / `observation.goal_image`. Batches
that already hold those keys (`affordhub train`, `lerobot-eval`) only get cropped and resized.

Images stay in [0, 1] (VISUAL -> IDENTITY); actions are min-max normalized to [-1, 1] when dataset stats are
given. Keeping LeRobot's default step names lets `lerobot-eval` / `lerobot-train` override `device_processor`
and the (un)normalizers as they do for built-in policies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from lerobot.configs import PipelineFeatureType, PolicyFeature
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, ProcessorStep, ProcessorStepRegistry
from lerobot.processor.converters import TransitionKey
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines

from affordhub.data.relabel import pick_goal_candidates
from affordhub.keys import OBS_GOAL_IMAGE, OBS_IMAGE
from affordhub.utils.images import center_crop_resize_tensor

from .configuration_affordance import AffordanceConfig


@ProcessorStepRegistry.register(name="affordhub_frame_pairs")
@dataclass
class FramePairsProcessorStep(ProcessorStep):
    """Camera `image_key` -> `observation.image` (+ `observation.goal_image`) at `image_size`.

    A (B, 1 + K, 3, H, W) stack (the current frame, then K goal candidates, as lerobot's `delta_timestamps` load
    them) becomes the current frame and one goal per row, drawn by `pick_goal_candidates` from the candidates'
    `<image_key>_is_pad` flags. Other observation keys stacked the same way keep their current frame only.
    """

    image_key: str = OBS_IMAGE
    image_size: int = 64

    def __call__(self, transition):
        observation = transition.get(TransitionKey.OBSERVATION)
        if not observation or self.image_key not in observation:
            return transition
        observation = dict(observation)
        frames = observation.pop(self.image_key)
        complementary = dict(transition.get(TransitionKey.COMPLEMENTARY_DATA) or {})
        if frames.ndim == 5:
            is_pad = complementary.get(f"{self.image_key}_is_pad")
            if is_pad is None:
                is_pad = torch.zeros(frames.shape[:2], dtype=torch.bool)
            is_pad = is_pad.to(frames.device)
            current, candidates = frames[:, 0], frames[:, 1:]
            if candidates.shape[1] == 0:
                raise ValueError(f"{self.image_key} holds only the current frame: the config loads no goal candidates")
            choice = pick_goal_candidates(is_pad[:, 1:])
            goal = candidates[torch.arange(len(choice), device=frames.device), choice.to(frames.device)]
            observation[OBS_GOAL_IMAGE] = goal
            frames = current
            for key, value in list(observation.items()):  # other keys lerobot stacked: keep the current frame
                if key != OBS_GOAL_IMAGE and torch.is_tensor(value) and f"{key}_is_pad" in complementary:
                    observation[key] = value[:, 0]
        observation[OBS_IMAGE] = frames
        for key in (OBS_IMAGE, OBS_GOAL_IMAGE):
            if key in observation:
                observation[key] = center_crop_resize_tensor(observation[key], self.image_size)
        new = dict(transition)
        new[TransitionKey.OBSERVATION] = observation
        return new

    def get_config(self) -> dict[str, Any]:
        return {"image_key": self.image_key, "image_size": self.image_size}

    def transform_features(self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]):
        observation = dict(features.get(PipelineFeatureType.OBSERVATION, {}))
        camera = observation.pop(self.image_key, None)
        if camera is not None:
            image = PolicyFeature(type=camera.type, shape=(camera.shape[0], self.image_size, self.image_size))
            observation[OBS_IMAGE] = image
            observation[OBS_GOAL_IMAGE] = image
        return {**features, PipelineFeatureType.OBSERVATION: observation}


def make_affordance_pre_post_processors(
    config: AffordanceConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]], PolicyProcessorPipeline[PolicyAction, PolicyAction]
]:
    """Build the preprocessor (rename, batch, frame pairs, device, normalize) and postprocessor (unnormalize, cpu)."""
    steps = make_default_policy_processor_steps(config, dataset_stats, normalizer_device=config.device)
    pairs = FramePairsProcessorStep(image_key=config.image_key, image_size=config.image_size)
    return make_policy_processor_pipelines(
        input_steps=[steps.rename_observations, steps.add_batch_dim, pairs, steps.to_device, steps.normalize],
        output_steps=[steps.unnormalize, steps.to_cpu],
    )


def load_affordance_pre_post_processors(
    pretrained_path: str, *, device: str | None = None, **hub_kwargs: Any
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]], PolicyProcessorPipeline[PolicyAction, PolicyAction]
]:
    """The preprocessor and postprocessor saved with a policy (a folder or a Hub repo), with their statistics.

    Loaded as lerobot's `make_pre_post_processors(config, pretrained_path=...)` loads them, without its policy
    factory; `device` overrides the preprocessor's device step, `hub_kwargs` (`revision`, `cache_dir`, `token`,
    `local_files_only`, ...) go to `PolicyProcessorPipeline.from_pretrained`.
    """
    from lerobot.processor.converters import (
        batch_to_transition,
        policy_action_to_transition,
        transition_to_batch,
        transition_to_policy_action,
    )
    from lerobot.utils.constants import POLICY_POSTPROCESSOR_DEFAULT_NAME, POLICY_PREPROCESSOR_DEFAULT_NAME

    preprocessor = PolicyProcessorPipeline.from_pretrained(
        pretrained_path,
        config_filename=f"{POLICY_PREPROCESSOR_DEFAULT_NAME}.json",
        overrides={"device_processor": {"device": device}} if device is not None else {},
        to_transition=batch_to_transition,
        to_output=transition_to_batch,
        **hub_kwargs,
    )
    postprocessor = PolicyProcessorPipeline.from_pretrained(
        pretrained_path,
        config_filename=f"{POLICY_POSTPROCESSOR_DEFAULT_NAME}.json",
        to_transition=policy_action_to_transition,
        to_output=transition_to_policy_action,
        **hub_kwargs,
    )
    return preprocessor, postprocessor
