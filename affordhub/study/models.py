"""Goal models for the study and the "try the model" page.

A goal model is an `affordhub.goals.GoalSampler`: `image_size` and
`sample_goals(images (B, 3, H, W) float in [0, 1], num_samples, temperature=..., generator=...) -> (B, N, 3, H, W)`.
`load_goal_model` resolves the PATH of a `NAME=PATH` model spec: the built-in `copy` reference, or any checkpoint
`affordhub.goals.load_goal_sampler` loads from a folder, the Hugging Face cache or the Hub.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import torch

COPY_MODEL = "copy"  # built-in reference: every goal is the input itself
MIN_TEMPERATURE, MAX_TEMPERATURE = 0.01, 10.0  # below 0.01, logits / temperature overflow float32 sampling
MODEL_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,39}$")


class CopyInputModel(torch.nn.Module):
    """Reference goal model that returns its input unchanged (plausible scene, no interaction).

    `image_size` is None: it takes any size, and the study gives it the study's image size.
    """

    image_size = None

    def sample_goals(
        self,
        images: torch.Tensor,
        num_samples: int = 8,
        temperature: float = 1.0,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """(B, 3, H, W) -> (B, num_samples, 3, H, W): `num_samples` copies of each input."""
        return images[:, None].expand(-1, num_samples, -1, -1, -1).clone()


def load_goal_model(source: str):
    """`copy` -> the copy-the-input reference; anything else -> `affordhub.goals.load_goal_sampler(source)`
    (any goal sampler type: the affordance policy, the baselines); raises ValueError naming the source."""
    from affordhub.goals import load_goal_sampler

    if source == COPY_MODEL:
        return CopyInputModel()
    return load_goal_sampler(source)


@dataclass(frozen=True)
class ModelSpec:
    """A `NAME=PATH` command-line model: the name shown in reports, where the weights come from."""

    name: str
    source: str

    @classmethod
    def parse(cls, text: str) -> ModelSpec:
        """Parse `NAME=PATH` (`PATH` may be `copy`); raises ValueError with the reason."""
        name, sep, source = text.partition("=")
        if not sep or not source:
            raise ValueError(f"model {text!r}: expected NAME=PATH (PATH a policy folder, a Hub repo id or 'copy')")
        if not MODEL_NAME.match(name):
            raise ValueError(
                f"model name {name!r}: use 1-40 letters, digits, '_', '.' or '-', starting with a letter or digit"
            )
        return cls(name, source)


def parse_model_specs(texts: list[str]) -> list[ModelSpec]:
    """Parse several `NAME=PATH` specs; names must be unique."""
    specs = [ModelSpec.parse(t) for t in texts]
    names = [s.name for s in specs]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"model names must be unique; repeated: {', '.join(duplicates)}")
    return specs
