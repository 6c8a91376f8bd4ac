"""Policies the evaluator can run: `scripted`, `random`, or any `from_pretrained` LeRobot policy.

Every adapter has the same small interface, used by the episode loop:

    policy.reset(env, seed)          # start of an episode (seeds any randomness of the policy)
    action = policy.act(obs, task)   # obs: the env's raw dict (pixels / agent_pos / goal_image)

`PolicySpec` is the picklable description a worker process rebuilds its policy from; parse it with
`parse_policy_spec`, which fails fast with `PolicyLoadError` for anything that cannot be evaluated.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from affordhub.errors import AffordhubError
from affordhub.evaluation.envs import EnvSuite

BUILTIN_POLICIES = ("scripted", "random")
DEFAULT_IMAGE_SIZE = 64
ACTION_DIM = 4
# Env observation key -> what it holds; the env's images are uint8 HWC, the state is float (4,).
ENV_IMAGE_KEYS = ("pixels", "goal_image")
ENV_STATE_KEY = "agent_pos"
PREPROCESSOR_FILE = "policy_preprocessor.json"
POSTPROCESSOR_FILE = "policy_postprocessor.json"
MAX_PROCESSOR_FILE_BYTES = 1 << 20  # a saved pipeline is a few KB of JSON; its statistics live in .safetensors
DEFAULT_ACTION_MODE = "delta"  # what a policy folder without a recorded `action_mode` was trained in


class PolicyLoadError(AffordhubError, ValueError):
    """A `--policy` that cannot be evaluated (missing, unreadable, or not fitting the environment)."""


def _one_line(err: Exception) -> str:
    """`Type: first line of the message`, for one-line user errors."""
    lines = str(err).splitlines()
    return f"{type(err).__name__}: {lines[0] if lines else ''}"


class ScriptedPolicy:
    """The task's privileged-state scripted expert (`affordhub.sim.experts`): the benchmark's upper reference."""

    def __init__(self, suite: EnvSuite):
        self._suite = suite
        self._expert = None

    def reset(self, env, seed: int) -> None:
        """Build a fresh expert for this episode's env (experts are deterministic given the state)."""
        self._expert = self._suite.make_expert(env)
        self._expert.reset()

    def act(self, obs: dict, task: str) -> np.ndarray:
        """The expert's next action; it reads the simulator state, not `obs`."""
        return np.asarray(self._expert.act(), dtype=np.float32)


def recorded_action_mode(config) -> str:
    """The env action mode a policy config records (`action_mode`); `DEFAULT_ACTION_MODE` when it has none."""
    return getattr(config, "action_mode", None) or DEFAULT_ACTION_MODE


def check_action_mode(recorded: str, requested: str | None, where: str) -> str:
    """The action mode to evaluate in: `requested` if given (it must equal `recorded`), else `recorded`.

    Raises `PolicyLoadError` on a mismatch: a policy is never silently run in another action space.
    """
    from affordhub.sim import ACTION_MODES

    for mode in (recorded, requested):
        if mode is not None and mode not in ACTION_MODES:
            raise PolicyLoadError(f"{where}: unknown action mode {mode!r}; choose one of {', '.join(ACTION_MODES)}")
    if requested is not None and requested != recorded:
        raise PolicyLoadError(
            f"{where}: the policy was trained with action_mode={recorded!r}; refusing to evaluate "
            f"it with action_mode={requested!r} (actions are not converted between modes)"
        )
    return recorded


class RandomPolicy:
    """Uniform random actions in [-1, 1]^4, seeded per episode: the benchmark's lower reference."""

    def __init__(self):
        self._rng = np.random.default_rng(0)

    def reset(self, env, seed: int) -> None:
        """Re-seed from the episode seed so the episode is repeatable."""
        self._rng = np.random.default_rng(seed)

    def act(self, obs: dict, task: str) -> np.ndarray:
        """A uniformly random action."""
        return self._rng.uniform(-1.0, 1.0, size=ACTION_DIM).astype(np.float32)


@dataclass(frozen=True)
class FeatureMatch:
    """How the env's observation feeds a LeRobot policy's `input_features`."""

    sources: dict[str, str]  # policy feature key -> env observation key
    image_size: int


def match_policy_features(input_features: dict, output_features: dict, where: str) -> FeatureMatch:
    """Map a policy's features onto the env's observation, or raise `PolicyLoadError` saying what does not fit.

    VISUAL features whose key mentions "goal" read the goal image, the single other VISUAL feature reads
    the overhead camera, `observation.state` reads `agent_pos` (ee x, y, z, gripper opening). A declared
    action must be 4-D (dx, dy, dz, gripper). Images must be square; the env renders at their size.
    """
    sources: dict[str, str] = {}
    image_sizes: set[int] = set()
    camera_keys = []
    for key, feature in input_features.items():
        kind = getattr(feature.type, "name", str(feature.type))
        shape = tuple(feature.shape)
        if kind == "VISUAL":
            if len(shape) != 3 or shape[0] != 3 or shape[1] != shape[2]:
                raise PolicyLoadError(
                    f"{where}: image feature {key!r} has shape {shape}; the env renders square RGB (3, S, S)"
                )
            image_sizes.add(shape[1])
            if "goal" in key.rsplit(".", 1)[-1]:
                sources[key] = "goal_image"
            else:
                camera_keys.append(key)
                sources[key] = "pixels"
        elif kind == "STATE":
            if shape != (4,):
                raise PolicyLoadError(
                    f"{where}: state feature {key!r} has shape {shape}; the env's agent_pos is (4,) [ee x, y, z, gripper]"
                )
            sources[key] = ENV_STATE_KEY
        else:
            raise PolicyLoadError(
                f"{where}: input feature {key!r} ({kind}) is not provided by the Panda env "
                "(it provides observation.image, observation.state, observation.goal_image)"
            )
    if len(camera_keys) > 1:
        raise PolicyLoadError(
            f"{where}: the policy expects {len(camera_keys)} cameras {camera_keys}; the env has one overhead camera"
        )
    if len(image_sizes) > 1:
        raise PolicyLoadError(f"{where}: image features have different sizes {sorted(image_sizes)}")
    # No ACTION feature: the env defines the action, as in lerobot's make_policy; its size is checked per step.
    actions = [tuple(f.shape) for f in output_features.values() if getattr(f.type, "name", "") == "ACTION"]
    if actions and actions != [(ACTION_DIM,)]:
        raise PolicyLoadError(
            f"{where}: the policy's action features {actions} do not match the env's 4-D action (dx, dy, dz, gripper)"
        )
    return FeatureMatch(sources=sources, image_size=image_sizes.pop() if image_sizes else DEFAULT_IMAGE_SIZE)


def resolve_pretrained_dir(path_or_repo: str) -> Path:
    """A local directory for `path_or_repo`: the directory itself, or a Hub snapshot (cache first, offline-safe)."""
    local = Path(path_or_repo).expanduser()
    if local.is_dir():
        return local
    if local.exists():
        raise PolicyLoadError(f"--policy {path_or_repo}: is a file; pass the checkpoint directory (with config.json)")
    from huggingface_hub import snapshot_download

    try:
        return Path(snapshot_download(repo_id=path_or_repo, allow_patterns=["*.json", "*.safetensors", "*.md"]))
    except Exception as err:  # HFValidationError, offline mode, missing repo, network: all mean "cannot load"
        raise PolicyLoadError(
            f"--policy {path_or_repo}: not a local directory and not loadable from the Hugging Face Hub "
            f"({_one_line(err)})"
        ) from None


def load_policy_config(directory: Path):
    """Read `config.json` of a LeRobot checkpoint (its `type` must be registered, e.g. `affordance`)."""
    import lerobot.policies  # noqa: F401  (registers LeRobot's built-in policy types: act, diffusion, ...)
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.utils.import_utils import register_third_party_plugins

    import affordhub.policies.affordance  # noqa: F401  (registers the affordance policy type)

    register_third_party_plugins()  # installed `lerobot_policy_*` packages, as lerobot-eval does

    if not (directory / "config.json").is_file():
        raise PolicyLoadError(
            f"{directory}: no config.json; pass a `save_pretrained` directory (e.g. .../pretrained_model)"
        )
    try:
        config = PreTrainedConfig.from_pretrained(directory)
    except Exception as err:
        raise PolicyLoadError(
            f"{directory / 'config.json'}: cannot be read as a LeRobot policy config ({_one_line(err)})"
        ) from None
    if getattr(config, "action_head_trained", True) is False:  # e.g. an affordance model after its prior stage
        raise PolicyLoadError(
            f"{directory}: its action head was never trained (stage {getattr(config, 'stage', '?')!r}), "
            "so every episode would fail; evaluate a policy trained to act"
        )
    return config


def check_saved_processors(directory: Path) -> None:
    """Refuse a policy folder whose saved pre/post-processor names a step that is not a registered one.

    lerobot would import and call whatever class path the JSON names (`subprocess.Popen` included);
    `affordhub.policies.processor_steps` restricts loading to registered steps, and this check says so as a
    one-line `PolicyLoadError` before any weights or worker processes are touched.
    """
    import json

    from affordhub.policies.processor_steps import UnknownProcessorStepError, check_pipeline_config

    for name in (PREPROCESSOR_FILE, POSTPROCESSOR_FILE):
        path = directory / name
        if not path.exists():
            continue
        if not path.is_file() or path.stat().st_size > MAX_PROCESSOR_FILE_BYTES:
            raise PolicyLoadError(f"{path}: not a regular JSON file of at most {MAX_PROCESSOR_FILE_BYTES} bytes")
        try:
            check_pipeline_config(json.loads(path.read_text(encoding="utf-8")))
        except (ValueError, RecursionError) as err:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
            raise PolicyLoadError(f"{path}: not a readable processor pipeline ({_one_line(err)})") from None
        except UnknownProcessorStepError as err:
            raise PolicyLoadError(f"{path}: {err}") from None


class PretrainedPolicy:
    """A LeRobot `PreTrainedPolicy` loaded with `from_pretrained`, with its saved processors when present."""

    def __init__(self, directory: Path, device: str = "cpu", config_module: str = ""):
        import torch
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        if config_module:  # registers the policy type in a fresh (spawned) process, as it was in the parent
            importlib.import_module(config_module)
        self._torch = torch
        self.directory = directory
        config = load_policy_config(directory)
        config.device = device
        self.match = match_policy_features(config.input_features, config.output_features, str(directory))
        try:
            self.policy = get_policy_class(config.type).from_pretrained(str(directory), config=config, strict=True)
        except Exception as err:
            raise PolicyLoadError(
                f"{directory}: cannot load the {config.type!r} policy weights ({_one_line(err)})"
            ) from None
        self.policy.eval()
        self.device = torch.device(device)
        self.preprocessor = self.postprocessor = None
        if (directory / PREPROCESSOR_FILE).is_file():
            check_saved_processors(directory)
            try:
                try:
                    self.preprocessor, self.postprocessor = make_pre_post_processors(
                        config,
                        pretrained_path=str(directory),
                        preprocessor_overrides={"device_processor": {"device": device}},
                    )
                except KeyError:  # pipelines saved without a device step: nothing to override
                    self.preprocessor, self.postprocessor = make_pre_post_processors(
                        config, pretrained_path=str(directory)
                    )
            except AffordhubError:
                raise
            except Exception as err:  # lerobot's reactions to a saved pipeline it cannot build
                raise PolicyLoadError(f"{directory}: cannot load the saved processors ({_one_line(err)})") from None

    def reset(self, env, seed: int) -> None:
        """Clear the policy's action/observation queues and seed torch so sampling policies are repeatable."""
        self._torch.manual_seed(seed)
        self.policy.reset()

    def act(self, obs: dict, task: str) -> np.ndarray:
        """Run `select_action` on the observation mapped to the policy's features; returns a (4,) action."""
        from affordhub.utils.images import to_float

        torch = self._torch
        batch: dict[str, Any] = {}
        for key, source in self.match.sources.items():
            value = torch.from_numpy(np.ascontiguousarray(obs[source]))
            if source in ENV_IMAGE_KEYS:
                value = to_float(value)
            batch[key] = value.float().unsqueeze(0).to(self.device)
        batch["task"] = [task]
        with torch.inference_mode():
            if self.preprocessor is not None:
                batch = self.preprocessor(batch)
            action = self.policy.select_action(batch)
            if self.postprocessor is not None:
                action = self.postprocessor(action)
        action = action.detach().to("cpu").float().numpy().reshape(-1)
        if action.shape != (ACTION_DIM,):
            raise ValueError(
                f"{self.directory}: select_action returned {action.size} values; the env needs {ACTION_DIM}"
            )
        return action


@dataclass(frozen=True)
class PolicySpec:
    """Picklable description of the policy to evaluate; `build()` makes the adapter (in each worker)."""

    kind: str  # "scripted" | "random" | "pretrained"
    source: str = ""  # what the user passed (a path or a Hub repo id) for "pretrained"
    directory: str = ""  # the resolved local checkpoint directory for "pretrained"
    device: str = "cpu"
    image_size: int = DEFAULT_IMAGE_SIZE
    label: str = field(default="")
    config_module: str = ""  # module defining the policy's config class, imported again in each worker
    action_mode: str = DEFAULT_ACTION_MODE  # the env action mode to evaluate in (the policy's own)

    def build(self, suite: EnvSuite):
        """The policy adapter (`reset(env, seed)`, `act(obs, task)`)."""
        if self.kind == "scripted":
            return ScriptedPolicy(suite)
        if self.kind == "random":
            return RandomPolicy()
        return PretrainedPolicy(Path(self.directory), self.device, self.config_module)


def _label_for(source: str, directory: Path) -> str:
    """A short row name for the results table: the run folder of a local checkpoint, or the repo id."""
    if not Path(source).expanduser().is_dir():
        return source
    parts = directory.resolve().parts
    # .../<run>/checkpoints/<step>/pretrained_model -> "<run>@<step>"
    if len(parts) >= 4 and parts[-1] == "pretrained_model" and parts[-3] == "checkpoints":
        return f"{parts[-4]}@{parts[-2]}"
    return parts[-1]


def parse_policy_spec(
    policy: str, device: str = "cpu", label: str | None = None, action_mode: str | None = None
) -> PolicySpec:
    """Turn `--policy` into a `PolicySpec`, checking the checkpoint's config against the env (no weights loaded).

    `action_mode`: None evaluates a checkpoint in the mode its config records (`recorded_action_mode`) and the
    built-in policies in "delta"; a given mode must match the checkpoint's. Raises `PolicyLoadError` with a
    one-line reason for a missing path, an unknown Hub repo, an unreadable config, features that do not fit the
    env, or an action-mode mismatch. Weights are checked when the policy is built.
    """
    if policy in BUILTIN_POLICIES:
        mode = check_action_mode(action_mode or DEFAULT_ACTION_MODE, action_mode, f"--policy {policy}")
        return PolicySpec(kind=policy, label=label or policy, action_mode=mode)
    directory = resolve_pretrained_dir(policy)
    config = load_policy_config(directory)
    match = match_policy_features(config.input_features, config.output_features, str(directory))
    check_saved_processors(directory)
    mode = check_action_mode(recorded_action_mode(config), action_mode, str(directory / "config.json"))
    return PolicySpec(
        kind="pretrained",
        source=policy,
        directory=str(directory),
        device=device,
        image_size=match.image_size,
        label=label or _label_for(policy, directory),
        config_module=type(config).__module__,
        action_mode=mode,
    )
