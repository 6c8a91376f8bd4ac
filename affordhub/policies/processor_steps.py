"""Saved processor pipelines name their steps; only steps of a known registry may be built from them.

lerobot's `DataProcessorPipeline.from_pretrained` builds each step of a `policy_preprocessor.json` from its
`registry_name` or, failing that, imports whatever dotted `class` path the file names and calls it with the
file's `config`: `{"class": "subprocess.Popen", "config": {"args": [...]}}` would run a command on the machine
of whoever loads the policy. `install()` replaces that resolution with `known_step_class`: a step is built
only from lerobot's `ProcessorStepRegistry` (lerobot's own steps and affordhub's `affordhub_frame_pairs`),
whether the file names it by `registry_name` or by the `module.ClassName` path of a registered class, and a
step's `state_file` must be a plain `.safetensors` name inside the policy folder. Nothing is imported by name
from the file. Importing `affordhub.policies.affordance` (the lerobot plugin shim does) installs it, so
`affordhub eval`, `affordhub train` and lerobot's own CLIs with the plugin all load pipelines this way.
"""

from __future__ import annotations

import re
from typing import Any

from affordhub.errors import AffordhubError

STATE_FILE_NAME = re.compile(r"[A-Za-z0-9_.-]+\.safetensors")


class UnknownProcessorStepError(AffordhubError, ImportError):
    """A saved pipeline names a step that is not a registered processor step (or a state file outside it)."""


def registered_steps() -> dict[str, type]:
    """Registry name -> class of every processor step registered with lerobot (lerobot's and affordhub's)."""
    import lerobot.processor  # noqa: F401  (importing it registers lerobot's built-in steps)
    from lerobot.processor.pipeline import ProcessorStepRegistry

    return dict(ProcessorStepRegistry._registry)


def _class_path(step_class: type) -> str:
    return f"{step_class.__module__}.{step_class.__qualname__}"


def known_step_class(step_entry: Any) -> tuple[type, str]:
    """(class, override key) of one saved step entry, resolved only among registered processor steps.

    Raises UnknownProcessorStepError for anything else: an unregistered name, an import path of a class that is
    not a registered step (`subprocess.Popen`, `os.system`), an entry that is not an object.
    """
    from lerobot.processor.pipeline import ProcessorStep

    if not isinstance(step_entry, dict):
        raise UnknownProcessorStepError(f"a processor step entry is a {type(step_entry).__name__}, not an object")
    registry = registered_steps()
    name, path = step_entry.get("registry_name"), step_entry.get("class")
    if name is not None:
        step_class, key = registry.get(name) if isinstance(name, str) else None, name
        if step_class is None:
            raise UnknownProcessorStepError(f"processor step {str(name)[:80]!r} is not a registered step: refused")
    else:
        by_path = {_class_path(cls): cls for cls in registry.values()}
        step_class = by_path.get(path) if isinstance(path, str) else None
        if step_class is None:
            raise UnknownProcessorStepError(
                f"processor step class {str(path)[:80]!r} is not a registered step: refused "
                "(saved pipelines may only name lerobot's or affordhub's registered processor steps)"
            )
        key = path.rsplit(".", 1)[-1]
    if not (isinstance(step_class, type) and issubclass(step_class, ProcessorStep)):
        raise UnknownProcessorStepError(f"processor step {key!r} is registered but is not a ProcessorStep: refused")
    state_file = step_entry.get("state_file")
    if state_file is not None and not (
        isinstance(state_file, str) and STATE_FILE_NAME.fullmatch(state_file) and state_file not in (".", "..")
    ):
        raise UnknownProcessorStepError(
            f"processor step {key!r}: state file {str(state_file)[:80]!r} is not a plain .safetensors file name"
        )
    return step_class, key


def check_pipeline_config(config: Any) -> None:
    """Refuse a loaded pipeline config (`policy_preprocessor.json` as JSON) naming any unknown step."""
    steps = config.get("steps") if isinstance(config, dict) else None
    if not isinstance(steps, list):
        raise UnknownProcessorStepError("a processor pipeline config must be an object with a 'steps' list")
    for entry in steps:
        known_step_class(entry)


def _resolve_known_step_class(cls, step_entry: dict[str, Any]) -> tuple[type, str]:
    return known_step_class(step_entry)


def install() -> None:
    """Make lerobot's pipeline loading resolve steps with `known_step_class` (idempotent)."""
    from lerobot.processor.pipeline import DataProcessorPipeline

    if getattr(DataProcessorPipeline._resolve_step_class, "__func__", None) is not _resolve_known_step_class:
        DataProcessorPipeline._resolve_step_class = classmethod(_resolve_known_step_class)
