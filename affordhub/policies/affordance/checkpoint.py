"""Loading and validation of affordance policy checkpoints: nothing is unpickled, nothing is trusted.

A checkpoint is `config.json` + `model.safetensors` (+ processors, `training_metadata.json`, `README.md`), in a
folder, the Hugging Face cache or a Hub repo. `load_checkpoint` validates `config.json` before any module is
built, compares every tensor name and shape of the weights' header with a policy built on the meta device (no
memory), and only then builds the real policy and loads its weights (checked finite). Every refusal is a
`CheckpointError` whose message names the file.
"""

from __future__ import annotations

import contextlib
import inspect
import io
import json
import os
from collections.abc import Callable
from contextvars import ContextVar
from pathlib import Path

import torch
from huggingface_hub import hf_hub_download
from huggingface_hub.errors import EntryNotFoundError, HFValidationError, LocalEntryNotFoundError
from lerobot.policies.pretrained import PreTrainedPolicy

from affordhub.errors import AffordhubError
from affordhub.utils.weights import check_weights_header, load_weights

from .configuration_affordance import AffordanceConfig

WEIGHTS_NAME = "model.safetensors"
CONFIG_NAME = "config.json"
METADATA_NAME = "training_metadata.json"
PREPROCESSOR_NAME = "policy_preprocessor.json"
_MODEL = "the model described by its config.json"
# The Hub arguments of lerobot's `PreTrainedPolicy.from_pretrained` (revision, force_download, token, ...):
# `load_checkpoint` hands them to lerobot and uses them for its own files (metadata, processors) too.
HUB_ARGUMENTS = tuple(
    name
    for name, parameter in inspect.signature(PreTrainedPolicy.from_pretrained).parameters.items()
    if parameter.kind is parameter.KEYWORD_ONLY and name not in ("config", "strict")
)
# While `load_checkpoint` runs: the keyword arguments of the policy and the default device to build it on.
_BUILDING: ContextVar[tuple[dict, torch.device]] = ContextVar("affordance_policy_building")


class CheckpointError(AffordhubError, ValueError):
    """A checkpoint file is missing, corrupt, or does not match the model; the message names the file."""


def load_checkpoint(
    policy_class: type[PreTrainedPolicy],
    lerobot_from_pretrained: Callable[..., PreTrainedPolicy],
    source: str,
    config: AffordanceConfig | None,
    strict: bool,
    kwargs: dict,
) -> PreTrainedPolicy:
    """The policy of checkpoint `source` (a folder, an HF cache entry or a Hub repo id), validated.

    `lerobot_from_pretrained` is lerobot's `PreTrainedPolicy.from_pretrained` bound to `policy_class`; it builds
    the policy on the meta device and calls `policy_class._load_as_safetensor`, which is `load_weights_into`.
    `kwargs` holds lerobot's Hub arguments (`HUB_ARGUMENTS`) and the policy's own keyword arguments.
    """
    hub_kwargs = {name: kwargs[name] for name in HUB_ARGUMENTS if name in kwargs}
    if not os.path.isdir(source) and (source.startswith((os.sep, ".", "~")) or os.path.exists(source)):
        raise CheckpointError(f"{source}: no such policy folder")
    if config is None:
        config_path = _resolve_file(source, CONFIG_NAME, hub_kwargs, required=True)
        config = _load_config(config_path)
    else:
        config_path = source
    try:
        with torch.device("meta"):
            policy_class(config)
    except (ValueError, TypeError, RuntimeError) as e:
        raise CheckpointError(f"{config_path}: no model can be built from it ({type(e).__name__}: {e})") from e
    policy_kwargs = {name: value for name, value in kwargs.items() if name not in HUB_ARGUMENTS}
    building = _BUILDING.set((policy_kwargs, torch.get_default_device()))
    try:
        # lerobot prints "Loading weights from local directory"; affordhub's commands keep stdout for their output
        with torch.device("meta"), contextlib.redirect_stdout(io.StringIO()):
            policy = lerobot_from_pretrained(source, config=config, strict=strict, **kwargs)
    except HFValidationError as e:
        raise CheckpointError(f"{source}: neither a policy folder nor a valid Hub repo id ({e})") from e
    except (EntryNotFoundError, FileNotFoundError) as e:  # lerobot turns the Hub's 404 into FileNotFoundError
        raise CheckpointError(f"{source}/{WEIGHTS_NAME}: not found locally, in the HF cache or on the Hub ({e})") from e
    finally:
        _BUILDING.reset(building)

    metadata_path = _resolve_file(source, METADATA_NAME, hub_kwargs, required=False)
    if metadata_path is not None:
        try:
            policy.training_metadata = json.loads(Path(metadata_path).read_text())
        except json.JSONDecodeError as e:
            raise CheckpointError(f"{metadata_path}: not valid JSON ({e})") from e
    if _resolve_file(source, PREPROCESSOR_NAME, hub_kwargs, required=False) is not None:
        policy._processor_source = (source, hub_kwargs)
    return policy


def load_weights_into(
    policy_class: type[PreTrainedPolicy], model: PreTrainedPolicy, model_file: str, strict: bool
) -> PreTrainedPolicy:
    """lerobot's `_load_as_safetensor` hook: read `model_file` into the policy lerobot built (on the meta device).

    The file's header (names, shapes, dtype kinds: `affordhub.utils.weights`) is checked against that policy's
    tensors first; only then is the real policy built (with the keyword arguments given to `load_checkpoint`) and
    its weights loaded, checked finite. A policy that is
    not on the meta device is loaded into as it is.
    """
    if not os.path.isfile(model_file):
        raise CheckpointError(f"{model_file}: file not found")
    check_weights_header(model_file, model.state_dict(), strict, CheckpointError, _MODEL)
    policy = model
    if any(tensor.is_meta for tensor in model.state_dict().values()):
        policy_kwargs, device = _BUILDING.get(({}, torch.device("cpu")))
        with torch.device(device):
            policy = policy_class(model.config, **policy_kwargs)
    load_weights(policy, model_file, strict, CheckpointError)
    return policy


def _resolve_file(source: str, filename: str, hub_kwargs: dict, required: bool) -> str | None:
    """Local path of `filename` in a folder or a Hub repo (via the HF cache); None if absent and not required."""
    if os.path.isdir(source):
        path = os.path.join(source, filename)
        if os.path.isfile(path):
            return path
        if required:
            raise CheckpointError(f"{path}: file not found")
        return None
    try:
        return hf_hub_download(repo_id=source, filename=filename, **hub_kwargs)
    except HFValidationError as e:
        raise CheckpointError(f"{source}: neither a policy folder nor a valid Hub repo id ({e})") from e
    except (EntryNotFoundError, LocalEntryNotFoundError) as e:
        if required:
            raise CheckpointError(f"{source}/{filename}: not found locally, in the HF cache or on the Hub ({e})") from e
        return None


def _load_config(config_path: str) -> AffordanceConfig:
    try:
        raw = json.loads(Path(config_path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CheckpointError(f"{config_path}: not valid JSON ({e})") from e
    if not isinstance(raw, dict) or raw.get("type") != "affordance":
        found = raw.get("type") if isinstance(raw, dict) else type(raw).__name__
        raise CheckpointError(f"{config_path}: not an affordance policy config (type {found!r})")
    try:
        return AffordanceConfig.from_pretrained(str(Path(config_path).parent))
    except Exception as e:  # draccus reports unknown or ill-typed fields with its own exception types
        cause = e
        # draccus wraps the field checks' ValueError in a generic "Couldn't instantiate class": report the check.
        while str(cause).startswith("Couldn't instantiate") and (cause.__cause__ or cause.__context__):
            cause = cause.__cause__ or cause.__context__
        detail = str(cause) or type(cause).__name__  # a MemoryError, say, has no message of its own
        raise CheckpointError(f"{config_path}: invalid affordance config: {detail}") from e
