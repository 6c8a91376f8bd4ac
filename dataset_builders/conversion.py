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
from affordhub.utils.options import bounds_problems, option
from dataset_builders.base import DecodeLimits, Source

WORK_DIR = ".affordhub_work"
REPORT_FILE = "conversion_report.json"
PROVENANCE_FILE = "provenance.jsonl"
MIN_VIDEO_SIZE = 32  # libsvtav1 dies with SIGFPE on smaller frames
MAX_SIZE = 1024  # output side; 64 is the paper's, a 100000-pixel side would only fail item by item out of memory
MAX_WORKERS = 64
# A shard or rank lists its items from bounds of every shard: K shards cost K-sized lists and K runs.
MAX_SHARDS = 10_000
MAX_TASKS = 1000  # ranks of one datatrove pipeline (Slurm's default MaxArraySize is 1001)
MAX_CPUS_PER_TASK = 256


class ConversionError(AffordhubError):
    """A conversion that cannot start or go on (bad options, unusable SRC, OUT in the way)."""


@dataclass
class ConvertOptions:
    """Options of one conversion; the CLI builds them with `dataset_builders.cli.options_from_args`."""

    repo_id: str | None = None
    size: int = option(64, low=8, high=MAX_SIZE)
    fps: float | None = option(None, low=0.01, high=1000.0)
    limit: int | None = option(None, low=1, high=10**9)
    workers: int = option(1, low=1, high=MAX_WORKERS)
    resume: bool = False
    overwrite: bool = False
    image_format: Literal["video", "png"] = "video"
    num_shards: int = option(1, low=1, high=MAX_SHARDS)
    shard_index: int = option(0, low=0, high=MAX_SHARDS - 1)
    progress: bool = True
    items_per_part: int = option(200, low=1, high=10**6)
    push_to_hub: bool = False
    private: bool = False
    max_frame_pixels: int = option(DecodeLimits.max_frame_pixels, low=1, high=2**28)
    max_episode_mb: int = option(DecodeLimits.max_episode_mb, low=1, high=2**16)

    @property
    def decode_limits(self) -> DecodeLimits:
        """What one work item may decode (given to the source)."""
        return DecodeLimits(max_frame_pixels=self.max_frame_pixels, max_episode_mb=self.max_episode_mb)

    def validate(self) -> None:
        """Raise ConversionError for values no conversion can use."""
        problems = bounds_problems(self)
        if self.image_format == "video" and self.size < MIN_VIDEO_SIZE:
            problems.append(
                f"--size {self.size} is below {MIN_VIDEO_SIZE}, the smallest frame the AV1 encoder takes: use --image-format png"
            )
        if self.image_format not in ("video", "png"):
            problems.append(f"--image-format must be video or png, got {self.image_format!r}")
        if self.shard_index >= self.num_shards:
            problems.append(f"--shard-index must be in [0, {self.num_shards}), got {self.shard_index}")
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
    workers_used: int = 1  # processes that wrote parts at once (`workers.plan_workers`: at most the free cores)
    workers_note: str = ""  # why fewer workers ran than --workers asked for, if they did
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
