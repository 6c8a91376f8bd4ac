"""What a conversion is given and what it gives back: its options, its report, its error, its file names.

Every module of the writer (`planning`, `parts`, `workers`, `assembly`, `writer`) and `merge` share these;
they import nothing of the writer themselves.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from affordhub.errors import AffordhubError
from affordhub.utils.files import write_json_atomic
from dataset_builders.base import DecodeLimits, Source

WORK_DIR = ".affordhub_work"
REPORT_FILE = "conversion_report.json"
PROVENANCE_FILE = "provenance.jsonl"
MIN_VIDEO_SIZE = 32  # libsvtav1 dies with SIGFPE on smaller frames
MAX_SIZE = 1024  # output side; 64 is the paper's, a 100000-pixel side would only fail item by item out of memory
MAX_WORKERS = 64


class ConversionError(AffordhubError):
    """A conversion that cannot start or go on (bad options, unusable SRC, OUT in the way)."""


@dataclass
class ConvertOptions:
    """Options of one conversion; the CLI builds them with `dataset_builders.cli.options_from_args`."""

    repo_id: str | None = None
    size: int = 64
    fps: float | None = None
    limit: int | None = None
    workers: int = 1
    resume: bool = False
    overwrite: bool = False
    image_format: Literal["video", "png"] = "video"
    num_shards: int = 1
    shard_index: int = 0
    progress: bool = True
    items_per_part: int = 200
    push_to_hub: bool = False
    private: bool = False
    max_frame_pixels: int = DecodeLimits.max_frame_pixels
    max_episode_mb: int = DecodeLimits.max_episode_mb

    @property
    def decode_limits(self) -> DecodeLimits:
        """What one work item may decode (given to the source)."""
        return DecodeLimits(max_frame_pixels=self.max_frame_pixels, max_episode_mb=self.max_episode_mb)

    def validate(self) -> None:
        """Raise ConversionError for values no conversion can use."""
        problems = []
        if not 8 <= self.size <= MAX_SIZE:
            problems.append(f"--size must be in [8, {MAX_SIZE}], got {self.size}")
        if self.fps is not None and self.fps <= 0:
            problems.append(f"--fps must be positive, got {self.fps}")
        if self.limit is not None and self.limit < 1:
            problems.append(f"--limit must be at least 1, got {self.limit}")
        if not 1 <= self.workers <= MAX_WORKERS:
            problems.append(f"--workers must be in [1, {MAX_WORKERS}], got {self.workers}")
        if not 1 <= self.max_frame_pixels <= 2**28:
            problems.append(f"--max-frame-pixels must be in [1, {2**28}], got {self.max_frame_pixels}")
        if not 1 <= self.max_episode_mb <= 2**16:
            problems.append(f"--max-episode-mb must be in [1, {2**16}], got {self.max_episode_mb}")
        if self.image_format == "video" and self.size < MIN_VIDEO_SIZE:
            problems.append(
                f"--size {self.size} is below {MIN_VIDEO_SIZE}, the smallest frame the AV1 encoder takes: use --image-format png"
            )
        if self.image_format not in ("video", "png"):
            problems.append(f"--image-format must be video or png, got {self.image_format!r}")
        if self.num_shards < 1 or not 0 <= self.shard_index < self.num_shards:
            problems.append(f"--shard-index must be in [0, {self.num_shards}), got {self.shard_index}")
        if not 1 <= self.items_per_part <= 10**6:
            problems.append(f"--items-per-part must be in [1, {10**6}], got {self.items_per_part}")
        if self.resume and self.overwrite:
            problems.append("--resume and --overwrite exclude each other")
        if problems:
            raise ConversionError("; ".join(problems))


@dataclass
class ConversionReport:
    """What a conversion produced; saved as `OUT/meta/conversion_report.json`."""

    source: str
    src: str
    out: str
    repo_id: str
    fps: int | None = None
    items_total: int = 0
    episodes_written: int = 0
    frames_written: int = 0
    skipped: list[dict] = field(default_factory=list)
    options: dict = field(default_factory=dict)
    source_options: dict = field(default_factory=dict)
    parts: int = 0
    resumed: bool = False
    fingerprint: dict = field(default_factory=dict)  # what a later --resume into this OUT must match
    elapsed_s: float = 0.0
    finished_at: str = ""

    def to_dict(self) -> dict:
        """The report as plain JSON-serialisable data."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> ConversionReport:
        """Rebuild a report saved by `save` (unknown keys are ignored)."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})

    def save(self, path: Path) -> None:
        """Write the report as JSON, atomically."""
        save_json(path, self.to_dict())


def save_json(path: Path, data: Any) -> None:
    """Write `data` (numpy values and paths allowed) as indented JSON to `path`, atomically."""
    write_json_atomic(path, data, indent=2, default=json_default)


def json_default(value: Any) -> Any:
    """`json.dumps(default=...)` for the numpy scalars, arrays and paths that episode metadata may hold."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def source_option_values(source: Source) -> dict:
    """The source's options as plain data (its `options_class` fields, in declaration order)."""
    return dataclasses.asdict(source.options)
