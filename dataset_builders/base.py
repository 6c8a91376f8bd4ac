"""The contract between a source reader and the shared dataset writer.

A source module only knows how to find its work items and read one of them into `Episode`s.
Everything else (resizing, LeRobot writing, sharding, parallel workers, resume, the error report)
belongs to the writer (`dataset_builders.writer` and the steps it runs: planning, parts, workers,
assembly). Adding a source is one new module that subclasses `Source`
and decorates it with `@register_source`; its options are a small frozen dataclass (`options_class`), from
which the CLI makes its arguments (`affordhub.utils.options`) and the writer its resume fingerprint.
"""

from __future__ import annotations

import abc
import os
import stat
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from affordhub.errors import AffordhubError
from affordhub.utils.options import check_bounds


@dataclass
class Episode:
    """One episode as read from a source, at source resolution, before any resizing.

    frames: (T, H, W, 3) uint8, RGB order.
    state / action: (T, D) float32 or None when the source has none.
    metadata: provenance kept per episode (source file or id, labels, outcome, ...); JSON-serialisable.
    images: further per-frame images, (T, H, W, 3) uint8 each, keyed by the feature name the source declares in
        `extra_image_keys` (e.g. `observation.goal_image`).
    """

    key: str
    frames: np.ndarray
    fps: float
    task: str
    state: np.ndarray | None = None
    action: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    images: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class DecodeLimits:
    """How much one work item may decode: checked by the sources before (and while) decoding.

    max_frame_pixels: width x height a frame may declare (a tiny JPEG or video header can claim 20000 x 20000).
    max_episode_mb: decoded RGB frames of one episode, in MiB (frames x height x width x 3 bytes).
    Set from `--max-frame-pixels` / `--max-episode-mb`; an item over a limit is skipped with the reason.
    """

    max_frame_pixels: int = 4096 * 4096
    max_episode_mb: int = 2048

    @property
    def max_episode_bytes(self) -> int:
        """`max_episode_mb` in bytes."""
        return self.max_episode_mb * 2**20

    def check_episode(self, path: str | Path, num_frames: int, height: int, width: int, held_bytes: int = 0) -> None:
        """Raise SourceError when `num_frames` RGB frames of height x width (plus `held_bytes` of the episode's
        data already in memory) would exceed `max_episode_mb`."""
        decoded = num_frames * height * width * 3
        if decoded + held_bytes > self.max_episode_bytes:
            held = f" besides {held_bytes / 2**20:.1f} MiB of source data" if held_bytes else ""
            raise SourceError(
                path,
                f"{num_frames} frames of {width}x{height} need {decoded / 2**20:.0f} MiB decoded{held}, "
                f"above the limit of {self.max_episode_mb} MiB (--max-episode-mb)",
            )


class SourceError(AffordhubError):
    """Bad input in one work item: the writer records `path` and `reason` and goes on."""

    def __init__(self, path: str | Path, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path = str(path)
        self.reason = reason


FILE_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)


def regular_file_in(root: str | Path, path: str | Path) -> Path:
    """`path` resolved to the regular file it is, which must lie inside `root`; SourceError (the skip) otherwise.

    What every source reads (a video, an `.h5f`, an `.npy`, an annotation or split list) goes through here:
    a link is followed, but one that ends outside `root` is refused, as is anything that is not a regular file
    (a FIFO would block the reader forever, a device would never end). Only `stat` is used, nothing is opened.
    """
    path = Path(path)
    try:
        resolved = Path(os.path.realpath(path, strict=True))
        mode = os.stat(resolved).st_mode
    except FileNotFoundError:
        raise SourceError(path, "missing (or a link to nothing)") from None
    except (OSError, RuntimeError) as error:  # a loop of links, no permission
        raise SourceError(path, f"cannot be resolved ({type(error).__name__}: {error})") from None
    if not resolved.is_relative_to(os.path.realpath(root)):
        raise SourceError(path, "is a link to a file outside SRC: refused")
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in FILE_KINDS if test(mode)), "not a regular file")
        raise SourceError(path, f"is {kind}, not a regular file: refused")
    return resolved


@dataclass(frozen=True)
class NoOptions:
    """The options of a source that has none of its own."""


class Source(abc.ABC):
    """A reader for one on-disk format.

    Subclasses set `name`, `license` (an SPDX id or "other"), `citation`, and the per-frame
    `state_names` / `action_names` they emit (empty tuple when none). `fps` is the nominal frame
    rate of the source (None: the writer reads it from the first readable episode); `robot_type`
    goes into the LeRobot metadata. `options_class` is the frozen dataclass of its options (fields made with
    `affordhub.utils.options.option`, so each has its `--help`). `extra_image_keys` names further image features
    every episode carries in `Episode.images` (written like the main image, same size and format). A source must
    be picklable: `--workers N` sends it to worker processes.
    """

    name: ClassVar[str]
    license: ClassVar[str]
    description: ClassVar[str] = ""
    citation: ClassVar[str] = ""
    state_names: ClassVar[tuple[str, ...]] = ()
    action_names: ClassVar[tuple[str, ...]] = ()
    fps: ClassVar[float | None] = None
    robot_type: ClassVar[str | None] = None
    options_class: ClassVar[type] = NoOptions
    extra_image_keys: ClassVar[tuple[str, ...]] = ()
    # What one work item may decode; the writer sets it from the conversion's options before reading.
    limits: DecodeLimits = DecodeLimits()

    def __init__(self, src: Path, options: Any = None):
        self.src = Path(src)
        self.options = self.options_class() if options is None else options
        if not isinstance(self.options, self.options_class):
            raise TypeError(
                f"{type(self).__name__} takes {self.options_class.__name__}, got {type(self.options).__name__}"
            )
        check_bounds(self.options)

    def read_folders(self) -> list[Path]:
        """The folders this source reads; OUT may neither be, contain nor lie in one of them (default: SRC)."""
        return [self.src]

    def source_file(self, item: str | Path) -> Path:
        """The SRC-relative `item` as a regular file inside SRC (`regular_file_in`); SourceError if it is not one."""
        return regular_file_in(self.src, self.src / item)

    @abc.abstractmethod
    def list_items(self) -> list[str]:
        """Return the work items (a file path or a video id), stable and sorted; raise SourceError if SRC is unusable."""

    @abc.abstractmethod
    def read_item(self, item: str) -> Iterator[Episode]:
        """Yield the episodes of one work item; raise SourceError for bad input."""


SOURCES: dict[str, type[Source]] = {}


def register_source(cls: type[Source]) -> type[Source]:
    """Class decorator that makes a source available to `affordhub convert <name>`."""
    SOURCES[cls.name] = cls
    return cls
