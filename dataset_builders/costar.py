"""JHU CoSTAR Block Stacking Dataset v0.4 -> episodes: one `.h5f` attempt = one episode.

Frames are JPEG bytes in `image` (a normal JPEG: decoded to RGB here), 10 Hz. The outcome is in the
file name: `success` in the name is a success (as the official readers decide); `failure` also matches
`error.failure` (safety stops and crashes, often 0 frames, which are skipped). The official
`*_{train,val,test}_files.txt` split lists, when present under SRC, give each episode its `split`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affordhub.utils.options import option
from dataset_builders.base import Episode, Source, SourceError, register_source
from dataset_builders.image import decode_image_rgb

NOMINAL_FPS = 10
OUTCOMES = ("success", "failure", "all")


@dataclass(frozen=True)
class CostarOptions:
    """Options of the CoSTAR source."""

    outcome: str = option(
        "success",
        "attempts to keep: 'success' in the name, 'failure' in the name (task and error failures), or all",
        choices=OUTCOMES,
    )


def outcome_of(name: str) -> str:
    """`success`, `error_failure`, `task_failure` or `unknown`, from a CoSTAR file name."""
    if "success" in name:
        return "success"
    if "error.failure" in name:
        return "error_failure"
    if "failure" in name:
        return "task_failure"
    return "unknown"


def _text(value) -> str:
    return value.decode("utf-8", "replace") if isinstance(value, bytes | np.bytes_) else str(value)


@register_source
class CostarSource(Source):
    """Reads CoSTAR `.h5f` files found recursively under SRC; work items are paths relative to SRC."""

    name = "costar"
    license = "cc-by-4.0"
    description = (
        "JHU CoSTAR Block Stacking Dataset v0.4: UR5 + Robotiq gripper stacking coloured blocks, "
        "one Primesense RGB-D camera, 10 Hz (Hundt et al., 2019)."
    )
    citation = (
        "@article{hundt2019costar, title={The CoSTAR Block Stacking Dataset: Learning with Workspace "
        "Constraints}, author={Hundt, Andrew and others}, journal={IROS}, year={2019}}"
    )
    fps = NOMINAL_FPS
    robot_type = "ur5"
    state_names = ("x", "y", "z", "qx", "qy", "qz", "qw", "gripper")

    options_class = CostarOptions

    def __init__(self, src: Path, options: CostarOptions | None = None):
        super().__init__(src, options)
        self._splits: dict[str, str] | None = None

    def _official_splits(self) -> dict[str, str]:
        """File name -> 'train' / 'val' / 'test' from the dataset's `*_{train,val,test}_files.txt` lists.

        Raises SourceError naming the list when one cannot be read as UTF-8 text (the conversion then stops
        with that one-line error instead of dropping good episodes).
        """
        if self._splits is None:
            splits: dict[str, str] = {}
            for listing in sorted(self.src.rglob("*_files.txt")):
                split = listing.stem.rsplit("_", 2)[-2]
                if split not in ("train", "val", "test"):
                    continue
                try:
                    lines = listing.read_text(encoding="utf-8").splitlines()
                except (UnicodeDecodeError, OSError) as error:
                    raise SourceError(
                        listing, f"split list cannot be read as UTF-8 text ({type(error).__name__}: {error})"
                    ) from None
                for line in lines:
                    if line.strip():
                        splits.setdefault(line.strip().rsplit("/", 1)[-1], split)
            self._splits = splits
        return self._splits

    def list_items(self) -> list[str]:
        if not self.src.is_dir():
            raise SourceError(self.src, "not a folder")
        wanted = self.options.outcome
        self._official_splits()  # an unreadable split list stops the conversion here, naming the list
        items = []
        for path in self.src.rglob("*.h5f"):
            if wanted == "all" or wanted in path.name:
                items.append(str(path.relative_to(self.src)))
        return sorted(items)

    def read_item(self, item: str) -> Iterator[Episode]:
        import h5py

        path = self.src / item
        try:
            with h5py.File(path, "r") as data:
                missing = [key for key in ("image", "pose", "gripper") if key not in data]
                if missing:
                    raise SourceError(path, f"missing HDF5 keys {missing}")
                self._check_sizes(path, data)
                encoded = data["image"][()]
                if len(encoded) == 0:
                    raise SourceError(path, "0 frames")
                pose = np.asarray(data["pose"][()], np.float32)
                gripper = np.asarray(data["gripper"][()], np.float32).reshape(-1, 1)
                action_labels = np.asarray(data["label"][()]).reshape(-1) if "label" in data else None
                label_names = [_text(name) for name in data["labels_to_name"][()]] if "labels_to_name" in data else []
        except SourceError:
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as error:  # h5py's reactions to corrupt files
            raise SourceError(path, f"unreadable HDF5 file ({type(error).__name__}: {error})") from error
        num_frames = len(encoded)
        if pose.shape != (num_frames, 7) or gripper.shape[0] != num_frames:
            raise SourceError(path, f"pose {pose.shape} / gripper {gripper.shape} do not match {num_frames} frames")
        frames = self._decode_frames(path, encoded)
        actions_seen = []
        if action_labels is not None and label_names:
            for label in dict.fromkeys(int(x) for x in action_labels):
                if 0 <= label < len(label_names):
                    actions_seen.append(label_names[label])
        outcome = outcome_of(path.name)
        split = self._official_splits().get(path.name)  # None when no split list names the file
        yield Episode(
            key=f"costar/{item}",
            frames=frames,
            fps=NOMINAL_FPS,
            task="stack the coloured blocks"
            if outcome == "success"
            else f"stack the coloured blocks ({outcome.replace('_', ' ')})",
            state=np.concatenate([pose, gripper], axis=1),
            metadata={
                "source": self.name,
                "source_file": item,
                "outcome": outcome,
                "subset": path.parent.name,
                "split": split,
                "actions": actions_seen,
            },
        )

    def _check_sizes(self, path: Path, data) -> None:
        """Refuse datasets whose declared size is out of proportion before reading them (HDF5 data may be compressed)."""
        limit = self.limits.max_episode_bytes
        for key in ("image", "pose", "gripper", "label", "labels_to_name"):
            if key in data:
                dataset = data[key]
                if not hasattr(dataset, "shape") or dataset.shape is None:
                    raise SourceError(path, f"HDF5 key {key!r} is not a dataset")
                declared = int(np.prod(dataset.shape, dtype=np.int64)) * dataset.dtype.itemsize
                if declared > limit:
                    raise SourceError(
                        path,
                        f"HDF5 dataset {key!r} declares {declared / 2**20:.0f} MiB, above the limit of "
                        f"{self.limits.max_episode_mb} MiB (--max-episode-mb)",
                    )
        if data["image"].ndim != 1 or data["image"].dtype.kind not in "SO":
            raise SourceError(
                path,
                f"'image' must be a 1-D array of encoded frames, found {data['image'].shape} {data['image'].dtype}",
            )

    def _decode_frames(self, path: Path, encoded) -> np.ndarray:
        """Decode every JPEG with the declared-size and episode-size limits checked before the pixels are decoded."""
        frames = []
        for index, raw in enumerate(encoded):
            try:
                frame = decode_image_rgb(bytes(raw), self.limits.max_frame_pixels)
            except ValueError as error:
                raise SourceError(path, f"frame {index} cannot be decoded: {error}") from error
            if index == 0:
                self.limits.check_episode(path, len(encoded), *frame.shape[:2])
            elif frame.shape != frames[0].shape:
                raise SourceError(
                    path,
                    f"frame {index} is {frame.shape[1]}x{frame.shape[0]}, frame 0 is {frames[0].shape[1]}x{frames[0].shape[0]}",
                )
            frames.append(frame)
        return np.stack(frames)
