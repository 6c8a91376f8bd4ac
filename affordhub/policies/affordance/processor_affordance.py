"""Pre/post-processing pipelines of the `affordance` policy (LeRobot's default four steps).

Images stay in [0, 1] (VISUAL -> IDENTITY); actions are min-max normalized to [-1, 1] when dataset stats
are given. Keeping LeRobot's default step names lets `lerobot-eval` / `lerobot-train` override
`device_processor` and the (un)normalizers as they do for built-in policies.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from .configuration_affordance import AffordanceConfig


def make_affordance_pre_post_processors(
    config: AffordanceConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[PolicyProcessorPipeline[dict[str, Any], dict[str, Any]], PolicyProcessorPipeline[PolicyAction, PolicyAction]]:
    """Build the preprocessor (rename, batch, device, normalize) and postprocessor (unnormalize, to cpu)."""
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
