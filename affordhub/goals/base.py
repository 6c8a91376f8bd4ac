"""The goal-sampler interface and the loader that finds the right class from a checkpoint's `config.json`."""

from __future__ import annotations

import importlib
import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol, runtime_checkable

import torch

from affordhub.errors import AffordhubError

CONFIG_NAME = "config.json"


class GoalSamplerError(AffordhubError, ValueError):
    """A goal sampler that cannot be loaded (missing, unreadable, unknown type); the message names the source."""


@runtime_checkable
class GoalSampler(Protocol):
    """Imagines goal images for scenes.

    `image_size`: the side of the square images it takes and returns.
    `sample_goals(images, num_samples, temperature=1.0, generator=None)`: images (B, 3, H, W) float in [0, 1]
    -> goals (B, num_samples, 3, H, W) float in [0, 1]. A fixed `generator` seed gives the same goals for the
    same weights; `generator` may also be a sequence of B generators, one per image, which makes each image's
    goals independent of the rest of the batch (`affordhub.utils.generators`); `temperature` scales the sampling
    noise (its exact meaning is the model's).
    """

    image_size: int

    def sample_goals(
        self,
        images: torch.Tensor,
        num_samples: int = 8,
        temperature: float = 1.0,
        generator: torch.Generator | Sequence[torch.Generator] | None = None,
    ) -> torch.Tensor: ...


# config.json `type` -> "module:Class" whose `from_pretrained(path_or_repo, **kwargs)` returns a GoalSampler.
# Imported lazily, so loading one kind never imports the others.
_TYPES: dict[str, str] = {
    "affordance": "affordhub.policies.affordance.modeling_affordance:AffordancePolicy",
    "cvae": "affordhub.baselines.cvae:CVAEGoalModel",
    "pix2pix": "affordhub.baselines.pix2pix:Pix2PixGoalModel",
}


# Written samplers (no weights, no config.json), loaded as "written:NAME": the controls that learn nothing.
WRITTEN_PREFIX = "written:"
_WRITTEN: dict[str, str] = {
    "random-translation": "affordhub.goals.random_translation:RandomTranslationSampler",
}


def written_sampler_names() -> list[str]:
    """The NAMEs `load_goal_sampler("written:NAME")` knows."""
    return sorted(_WRITTEN)


def load_written_sampler(name: str, image_size: int = 64) -> GoalSampler:
    """The written sampler called `name` (e.g. "random-translation") for `image_size`-px images."""
    if name not in _WRITTEN:
        raise GoalSamplerError(
            f"{WRITTEN_PREFIX}{name}: no such written goal sampler; known: {', '.join(written_sampler_names())}"
        )
    return _import_target(_WRITTEN[name])(image_size=image_size)


def register_goal_sampler(type_name: str, target: str) -> None:
    """Make `load_goal_sampler` load checkpoints whose config says `type: type_name` with `target` ("module:Class")."""
    _TYPES[type_name] = target


def goal_sampler_types() -> list[str]:
    """The config `type`s `load_goal_sampler` knows."""
    return sorted(_TYPES)


def _config_path(source: str, revision: str | None) -> Path:
    local = Path(source).expanduser()
    if local.is_dir():
        path = local / CONFIG_NAME
        if not path.is_file():
            raise GoalSamplerError(f"{path}: file not found (a goal model folder has config.json + model.safetensors)")
        return path
    if local.exists() or source.startswith((os.sep, ".", "~")):
        raise GoalSamplerError(f"{source}: no such goal model folder")
    from huggingface_hub import hf_hub_download

    try:
        return Path(hf_hub_download(repo_id=source, filename=CONFIG_NAME, revision=revision))
    except Exception as error:  # invalid repo id, offline without a cached copy, missing repo or file
        first_line = (str(error).splitlines() or [""])[0]
        raise GoalSamplerError(
            f"{source}: not a folder and not loadable from the HF cache or the Hub "
            f"({type(error).__name__}: {first_line})"
        ) from None


def _import_target(target: str) -> Callable:
    module_name, class_name = target.split(":")
    return getattr(importlib.import_module(module_name), class_name)


def load_goal_sampler(path_or_repo: str | Path, revision: str | None = None, device: str | None = None) -> GoalSampler:
    """Load a goal sampler from a folder, the HF cache (works with HF_HUB_OFFLINE=1) or the Hub.

    The class comes from the `type` field of `config.json` (`affordance`, `cvae`, `pix2pix`); weights are
    safetensors only. `written:NAME` is a written sampler instead (`load_written_sampler`), which has no folder.
    Raises `GoalSamplerError` with a one-line reason when it cannot be loaded.
    """
    source = str(path_or_repo)
    if source.startswith(WRITTEN_PREFIX):
        return load_written_sampler(source[len(WRITTEN_PREFIX) :])
    config_path = _config_path(source, revision)
    try:
        type_name = json.loads(config_path.read_text()).get("type")
    except (json.JSONDecodeError, UnicodeDecodeError, AttributeError) as error:
        raise GoalSamplerError(f"{config_path}: not a JSON object ({error})") from None
    if type_name not in _TYPES:
        raise GoalSamplerError(
            f"{config_path}: type {type_name!r} is not a goal sampler; known: {', '.join(goal_sampler_types())}"
        )
    cls = _import_target(_TYPES[type_name])
    try:
        sampler = cls.from_pretrained(source, revision=revision)
    except GoalSamplerError:
        raise
    except Exception as error:  # CheckpointError and friends: one line naming the source
        first_line = (str(error).splitlines() or [""])[0]
        raise GoalSamplerError(
            f"{source}: cannot load the {type_name} goal model ({type(error).__name__}: {first_line})"
        ) from None
    if device is not None:
        sampler.to(device)
    sampler.eval()
    return sampler
