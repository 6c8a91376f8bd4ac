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


def decode_val_image(image: np.ndarray, inverted: bool = False) -> np.ndarray:
    """Turn one VAL `image_observation` into (H, W, 3) uint8 RGB, whichever variant it is.

    raw (480, 640, 3) BGR -> RGB; flat (6912,) C,W,H -> H,W,C; float images in [0, 1] are scaled to uint8.
    `inverted` undoes the release script's uint8 wrap-around, x -> (256 - x) mod 256.
    """
    image = np.asarray(image)
    if image.dtype.kind == "f":
        image = np.clip(np.rint(image * 255.0), 0, 255).astype(np.uint8)
    if image.dtype != np.uint8:
        raise ValueError(f"unsupported image dtype {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 3:
        rgb = image[:, :, ::-1]
    elif image.size == 3 * SMALL_SIDE * SMALL_SIDE:
        rgb = image.reshape(3, SMALL_SIDE, SMALL_SIDE).transpose(2, 1, 0)
    else:
        raise ValueError(f"unrecognised image_observation shape {image.shape}")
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
        inverted = self.options.val_inverted
        # Read every trajectory before yielding, so a bad one leaves no episode of this file behind.
        episodes = [self._episode(path, item, index, traj, inverted) for index, traj in enumerate(trajectories.ravel())]
        yield from episodes

    def _episode(self, path: Path, item: str, index: int, traj, inverted: bool) -> Episode:
        where = f"{path} (trajectory {index})"
        if not isinstance(traj, dict) or "observations" not in traj or "actions" not in traj:
            raise SourceError(where, "not a trajectory dict with 'observations' and 'actions'")
        observations, actions = list(traj["observations"]), list(traj["actions"])
        frames, states, kept_actions = [], [], []
        for step, observation in enumerate(observations):
            if not observation:  # VAL leaves some observation entries empty
                continue
            if step >= len(actions):
                raise SourceError(where, f"observation {step} has no action")
            try:
                frames.append(decode_val_image(observation["image_observation"], inverted))
                states.append(np.asarray(observation["state_observation"], np.float32).reshape(-1)[:3])
                action = np.asarray(actions[step], np.float32).reshape(-1)
            except (KeyError, ValueError, TypeError) as error:
                raise SourceError(where, f"bad observation {step}: {type(error).__name__}: {error}") from error
            if action.shape != (4,):
                raise SourceError(where, f"action {step} has shape {action.shape}, expected (4,)")
            kept_actions.append(action)
        if not frames:
            raise SourceError(where, "trajectory has no non-empty observation")
        if len({frame.shape for frame in frames}) != 1:
            raise SourceError(where, "image size changes inside the trajectory")
        self.limits.check_episode(where, len(frames), *frames[0].shape[:2])
        variant = "raw" if frames[0].shape[0] > SMALL_SIDE else "small"
        category = task_category(path)
        return Episode(
            key=f"berkeley/{item}#{index}",
            frames=np.stack(frames),
            fps=NOMINAL_FPS,
            task=f"sawyer manipulation ({category.replace('fixed_', '')})",
            state=np.stack(states),
            action=np.stack(kept_actions),
            metadata={
                "source": self.name,
                "source_file": item,
                "trajectory_index": index,
                "category": category,
                "image_variant": variant,
                "colour_inversion_undone": inverted,
                "empty_observations_skipped": len(observations) - len(frames),
            },
        )
