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
from dataset_builders.base import Episode, Source, SourceError, register_source, regular_file_in
from dataset_builders.image import decode_image_rgb

NOMINAL_FPS = 10
OUTCOMES = ("success", "failure", "all")
READ_KEYS = ("image", "pose", "gripper", "label", "labels_to_name")
REQUIRED_KEYS = ("image", "pose", "gripper")
# Reading one chunk decompresses all of it, whatever the dataset's extent: h5py's own chunks are at most 1 MiB.
MAX_CHUNK_BYTES = 64 * 2**20
# What one variable-length element costs in memory before its bytes (a Python object and its pointer).
VLEN_ELEMENT_BYTES = 64
# HDF5 filters that decompress into the declared chunk: deflate, shuffle, fletcher32, szip, lzf.
KNOWN_FILTERS = {1: "deflate", 2: "shuffle", 3: "fletcher32", 4: "szip", 32000: "lzf"}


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
                    lines = regular_file_in(self.src, listing).read_text(encoding="utf-8").splitlines()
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
        self.source_file(item)
        try:
            with h5py.File(path, "r") as data:
                read_bytes = self._check_datasets(path, data)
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
        frames = self._decode_frames(path, encoded, read_bytes)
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

    def _check_datasets(self, path: Path, data) -> int:
        """Refuse, before reading anything, what would read outside the file or hold too much memory.

        Each key read must be a hard link to a dataset stored inside this file: an external link, external
        storage (`create_dataset(..., external=[...])`) or a virtual dataset would make HDF5 read other files.
        Its memory (declared elements x element size, variable-length elements at `VLEN_ELEMENT_BYTES` each
        plus their bytes, which HDF5 stores uncompressed in the file, so at most the file's size, and at least
        one whole chunk, which HDF5 decompresses in full) is bounded per chunk and, summed over the keys, by
        `--max-episode-mb`. Returns the bytes the keys will take in memory.
        """
        import h5py

        links = {key: data.get(key, getlink=True) for key in READ_KEYS}
        missing = [key for key in REQUIRED_KEYS if links[key] is None]
        if missing:
            raise SourceError(path, f"missing HDF5 keys {missing}")
        total = 0
        vlen_bytes = path.stat().st_size  # counted once, with the first variable-length key
        for key, link in links.items():
            if link is None:
                continue
            if not isinstance(link, h5py.HardLink):
                raise SourceError(
                    path, f"HDF5 key {key!r} is a {type(link).__name__}, not a dataset in the file: refused"
                )
            dataset = data[key]
            if not isinstance(dataset, h5py.Dataset) or dataset.shape is None:
                raise SourceError(path, f"HDF5 key {key!r} is not a dataset")
            total += self._dataset_bytes(path, key, dataset)
            if dataset.dtype.kind == "O":
                total, vlen_bytes = total + vlen_bytes, 0
            if total > self.limits.max_episode_bytes:
                raise SourceError(
                    path,
                    f"HDF5 datasets {[k for k in READ_KEYS if links[k] is not None]} declare "
                    f"{total / 2**20:.0f} MiB or more in memory, above the limit of {self.limits.max_episode_mb} MiB "
                    "(--max-episode-mb)",
                )
        image = data["image"]
        if image.ndim != 1 or not (image.dtype.kind == "S" or h5py.check_vlen_dtype(image.dtype) in (bytes, str)):
            raise SourceError(path, f"'image' must be a 1-D array of encoded frames, found {image.shape} {image.dtype}")
        return total

    def _dataset_bytes(self, path: Path, key: str, dataset) -> int:
        """What reading `dataset` whole costs in memory; SourceError when it reads outside the file or a chunk is too big."""
        import h5py

        plist = dataset.id.get_create_plist()
        if dataset.is_virtual or plist.get_layout() == h5py.h5d.VIRTUAL:
            raise SourceError(path, f"HDF5 dataset {key!r} is a virtual dataset (it maps other files): refused")
        if plist.get_external_count():
            raise SourceError(path, f"HDF5 dataset {key!r} is stored in external files: refused")
        for index in range(plist.get_nfilters()):
            filter_id = plist.get_filter(index)[0]
            if filter_id not in KNOWN_FILTERS:
                raise SourceError(path, f"HDF5 dataset {key!r} uses the unknown filter {filter_id}: refused")
        dtype = dataset.dtype
        if dtype.kind == "O" and h5py.check_vlen_dtype(dtype) not in (bytes, str):
            raise SourceError(path, f"HDF5 dataset {key!r} holds {dtype.metadata or dtype}, not numbers or text")
        if dtype.kind not in "biufSO" or dtype.fields is not None or dtype.subdtype is not None:
            raise SourceError(path, f"HDF5 dataset {key!r} has the unsupported type {dtype}")
        element = VLEN_ELEMENT_BYTES if dtype.kind == "O" else dtype.itemsize
        declared = int(np.prod(dataset.shape, dtype=np.int64)) * element
        chunk = int(np.prod(dataset.chunks, dtype=np.int64)) * element if dataset.chunks else 0
        if chunk > MAX_CHUNK_BYTES:
            raise SourceError(
                path,
                f"HDF5 dataset {key!r} declares chunks of {chunk / 2**20:.0f} MiB, above {MAX_CHUNK_BYTES // 2**20} MiB",
            )
        return declared + chunk

    def _decode_frames(self, path: Path, encoded, read_bytes: int) -> np.ndarray:
        """Decode every JPEG with the declared-size and episode-size limits checked before the pixels are decoded.

        The episode limit covers the decoded frames together with the `read_bytes` the HDF5 data already holds.
        """
        frames = []
        for index, raw in enumerate(encoded):
            try:
                frame = decode_image_rgb(bytes(raw), self.limits.max_frame_pixels)
            except ValueError as error:
                raise SourceError(path, f"frame {index} cannot be decoded: {error}") from error
            if index == 0:
                self.limits.check_episode(path, len(encoded), *frame.shape[:2], held_bytes=read_bytes)
            elif frame.shape != frames[0].shape:
                raise SourceError(
                    path,
                    f"frame {index} is {frame.shape[1]}x{frame.shape[0]}, frame 0 is {frames[0].shape[1]}x{frames[0].shape[0]}",
                )
            frames.append(frame)
        return np.stack(frames)
