"""Berkeley VAL (Khazatsky*, Nair* et al., ICRA 2021) Sawyer trajectories -> episodes.

SRC is searched recursively for `.npy` files, each an object array of trajectory dicts
(`observations`, `actions`, ...). One trajectory = one episode. Two image variants exist:
- raw: `image_observation` (480, 640, 3) uint8 **BGR** (cv2 capture);
- small / release_rl: (6912,) uint8 = 48x48x3 flattened in **C, W, H** order, already RGB.
The small files may carry a uint8 wrap-around (x -> 256 - x) from a bug in the release script;
`--val-inverted` undoes it when you know your files have it (it is never guessed).
"""

from __future__ import annotations

import pickle
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affordhub.utils.options import option
from dataset_builders.base import Episode, Source, SourceError, register_source
from dataset_builders.safe_pickle import UnsafePickleError, load_npy_restricted

NOMINAL_FPS = 5
SMALL_SIDE = 48
CATEGORIES = ("fixed_pnp", "fixed_tray", "fixed_pot", "fixed_drawer")


@dataclass(frozen=True)
class BerkeleyValOptions:
    """Options of the Berkeley VAL source."""

    trust_pickle: bool = option(
        False, "load the .npy pickles with numpy's full unpickler (runs code from the file: only for files you trust)"
    )
    val_inverted: bool = option(
        False, "undo the uint8 colour wrap-around (x -> 256 - x) some released 48x48 files carry"
    )


def val_image_size(image) -> tuple[int, int]:
    """(height, width) that `decode_val_image` gives for `image`, checked without decoding; ValueError if none."""
    if not isinstance(image, np.ndarray) or not (image.dtype == np.uint8 or image.dtype.kind == "f"):
        raise ValueError(f"unsupported image dtype {getattr(image, 'dtype', type(image).__name__)}")
    shape = image.shape
    if image.ndim == 3 and shape[2] == 3:
        return shape[0], shape[1]
    if image.size == 3 * SMALL_SIDE * SMALL_SIDE:
        return SMALL_SIDE, SMALL_SIDE
    raise ValueError(f"unrecognised image_observation shape {shape}")


def decode_val_image(image: np.ndarray, inverted: bool = False) -> np.ndarray:
    """Turn one VAL `image_observation` into (H, W, 3) uint8 RGB, whichever variant it is.

    raw (480, 640, 3) BGR -> RGB; flat (6912,) C,W,H -> H,W,C; float images in [0, 1] are scaled to uint8.
    `inverted` undoes the release script's uint8 wrap-around, x -> (256 - x) mod 256.
    """
    image = np.asarray(image)
    val_image_size(image)
    if image.dtype.kind == "f":
        image = np.clip(np.rint(image * 255.0), 0, 255).astype(np.uint8)
    if image.ndim == 3 and image.shape[2] == 3:
        rgb = image[:, :, ::-1]
    else:
        rgb = image.reshape(3, SMALL_SIDE, SMALL_SIDE).transpose(2, 1, 0)
    if inverted:
        rgb = ((256 - rgb.astype(np.int16)) % 256).astype(np.uint8)
    return np.ascontiguousarray(rgb)


def task_category(path: Path) -> str:
    """The VAL data category encoded in the file name (as VAL's own data preparation does)."""
    return next((category for category in CATEGORIES if category in path.name), "general")


@register_source
class BerkeleyValSource(Source):
    """Reads VAL `.npy` trajectory files; work items are file paths relative to SRC."""

    name = "berkeley"
    license = "other"
    description = (
        "Berkeley VAL: Sawyer robot manipulation trajectories (task, play and on-policy data) from "
        "'What Can I Do Here? Learning New Skills by Imagining Visual Affordances' (Khazatsky, Nair et al., ICRA 2021)."
    )
    citation = (
        "@inproceedings{khazatsky2021can, title={What can I do here? Learning new skills by imagining visual "
        "affordances}, author={Khazatsky, Alexander and Nair, Ashvin and Jing, Daniel and Levine, Sergey}, "
        "booktitle={ICRA}, year={2021}}"
    )
    fps = NOMINAL_FPS
    robot_type = "sawyer"
    state_names = ("ee_x", "ee_y", "ee_z")
    action_names = ("delta_x", "delta_y", "delta_z", "gripper")
    options_class = BerkeleyValOptions

    def list_items(self) -> list[str]:
        if not self.src.is_dir():
            raise SourceError(self.src, "not a folder")
        return sorted(str(path.relative_to(self.src)) for path in self.src.rglob("*.npy"))

    def _load(self, path: Path) -> np.ndarray:
        try:
            if self.options.trust_pickle:
                return np.load(path, allow_pickle=True)
            return load_npy_restricted(path)
        except UnsafePickleError as error:
            raise SourceError(path, f"{error} (pass --trust-pickle only if you trust this file)") from error
        except (ValueError, EOFError, OSError, pickle.UnpicklingError, AttributeError, TypeError) as error:
            raise SourceError(path, f"corrupt or truncated .npy ({type(error).__name__}: {error})") from error

    def read_item(self, item: str) -> Iterator[Episode]:
        path = self.src / item
        self.source_file(item)  # a regular file inside SRC, or the item is skipped
        trajectories = self._load(path)
        if trajectories.dtype != object:
            raise SourceError(path, f"expected an object array of trajectory dicts, found dtype {trajectories.dtype}")
        # Check every trajectory (its steps, and its frames' decoded size against the limits) before decoding any
        # frame: a bad one leaves no episode of this file behind, and one frame the pickle references a thousand
        # times is refused before it is decoded a thousand times. Episodes are then decoded one at a time.
        checked = [self._check_trajectory(path, index, traj) for index, traj in enumerate(trajectories.ravel())]
        inverted = self.options.val_inverted
        for index, (images, states, actions, skipped) in enumerate(checked):
            yield self._episode(item, index, images, states, actions, skipped, inverted)

    def _check_trajectory(self, path: Path, index: int, traj) -> tuple[list, np.ndarray, np.ndarray, int]:
        """The trajectory's images (undecoded), states, actions and empty-observation count, or SourceError."""
        where = f"{path} (trajectory {index})"
        if not isinstance(traj, dict) or "observations" not in traj or "actions" not in traj:
            raise SourceError(where, "not a trajectory dict with 'observations' and 'actions'")
        try:
            observations, actions = list(traj["observations"]), list(traj["actions"])
        except TypeError as error:
            raise SourceError(where, f"observations and actions must be sequences ({error})") from error
        images, states, kept_actions, sizes = [], [], [], set()
        for step, observation in enumerate(observations):
            if observation is None or (isinstance(observation, dict | list | tuple) and not observation):
                continue  # VAL leaves some observation entries empty
            if not isinstance(observation, dict):
                raise SourceError(where, f"observation {step} is a {type(observation).__name__}, not a dict")
            if step >= len(actions):
                raise SourceError(where, f"observation {step} has no action")
            try:
                image = np.asarray(observation["image_observation"])  # no copy of an array
                sizes.add(val_image_size(image))
                state = np.asarray(observation["state_observation"], np.float32).reshape(-1)[:3]
                action = np.asarray(actions[step], np.float32).reshape(-1)
            except (KeyError, ValueError, TypeError) as error:
                raise SourceError(where, f"bad observation {step}: {type(error).__name__}: {error}") from error
            if state.shape != (3,):
                raise SourceError(where, f"state {step} has {state.size} values, expected at least 3")
            if action.shape != (4,):
                raise SourceError(where, f"action {step} has shape {action.shape}, expected (4,)")
            images.append(image)
            states.append(state)
            kept_actions.append(action)
        if not images:
            raise SourceError(where, "trajectory has no non-empty observation")
        if len(sizes) != 1:
            raise SourceError(where, "image size changes inside the trajectory")
        self.limits.check_episode(where, len(images), *sizes.pop())
        return images, np.stack(states), np.stack(kept_actions), len(observations) - len(images)

    def _episode(self, item, index, images, states, actions, skipped: int, inverted: bool) -> Episode:
        frames = np.stack([decode_val_image(image, inverted) for image in images])
        variant = "raw" if frames.shape[1] > SMALL_SIDE else "small"
        category = task_category(self.src / item)
        return Episode(
            key=f"berkeley/{item}#{index}",
            frames=frames,
            fps=NOMINAL_FPS,
            task=f"sawyer manipulation ({category.replace('fixed_', '')})",
            state=states,
            action=actions,
            metadata={
                "source": self.name,
                "source_file": item,
                "trajectory_index": index,
                "category": category,
                "image_variant": variant,
                "colour_inversion_undone": inverted,
                "empty_observations_skipped": skipped,
            },
        )
