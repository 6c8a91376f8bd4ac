"""The one shared writer: any registered `Source` -> a LeRobot v3 dataset written by lerobot itself.

How a conversion runs (and why it survives SIGKILL):
1. The work items of the source (after `--limit` and `--num-shards/--shard-index`) are cut into fixed
   contiguous *parts*. The plan is saved in `OUT/.affordhub_work/state.json` on the first run and
   reused by `--resume`, so part boundaries never depend on timing or on `--workers`.
2. Each part is written as a complete LeRobot dataset (`LeRobotDataset.create` / `add_frame` /
   `save_episode` / `finalize`) in `parts/part-NNNNN.tmp/` and atomically renamed to `parts/part-NNNNN/`
   when done. A killed run loses at most the parts in flight; `--resume` deletes their `.tmp` folders
   and writes them again from scratch, so no episode is lost or written twice.
   With `--workers N`, N parts are decoded, resized and written at the same time in worker processes.
3. The finished parts are joined in part order with lerobot's `aggregate_datasets` into
   `assembled.tmp/`, which also receives the provenance table, the conversion report and the dataset
   card, and is renamed to `assembled/`; its entries are then moved into OUT and the work folder is
   removed. Every step is either atomic or redone on resume.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from affordhub.errors import AffordhubError
from affordhub.keys import ACTION, OBS_IMAGE, OBS_STATE
from affordhub.utils.files import prepare_output_dir, write_json_atomic
from affordhub.utils.images import center_crop_resize
from affordhub.utils.pool import spawn_context, spawn_pool
from dataset_builders.base import DecodeLimits, Episode, Source, SourceError
from dataset_builders.image import subsample_indices

IMAGE_KEY, STATE_KEY, ACTION_KEY = OBS_IMAGE, OBS_STATE, ACTION  # the schema every source writes (lerobot's keys)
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
        _write_json_atomic(path, self.to_dict())


def _write_json_atomic(path: Path, data: Any) -> None:
    write_json_atomic(path, data, indent=2, default=_json_default)


def _json_default(value: Any) -> Any:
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


def dataset_features(source_cls: type[Source], size: int, image_format: str) -> dict:
    """LeRobot feature spec: the square RGB image (and the source's extra images), plus state / action when declared."""
    image = {
        "dtype": "video" if image_format == "video" else "image",
        "shape": (size, size, 3),
        "names": ["height", "width", "channels"],
    }
    features = {key: dict(image) for key in (IMAGE_KEY, *source_cls.extra_image_keys)}
    if source_cls.state_names:
        features[STATE_KEY] = {
            "dtype": "float32",
            "shape": (len(source_cls.state_names),),
            "names": list(source_cls.state_names),
        }
    if source_cls.action_names:
        features[ACTION_KEY] = {
            "dtype": "float32",
            "shape": (len(source_cls.action_names),),
            "names": list(source_cls.action_names),
        }
    return features


@dataclass
class _PartSpec:
    """Everything a worker needs to write one part."""

    index: int
    items: list[str]
    directory: Path
    repo_id: str
    fps: int
    size: int
    image_format: str


def prepare_episode(episode: Episode, source_cls: type[Source], fps: int, size: int) -> Episode:
    """Check an episode against its source's declared features, resample it to `fps` and resize its frames."""
    frames = np.asarray(episode.frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8 or len(frames) == 0:
        raise ValueError(f"frames must be (T, H, W, 3) uint8 with T > 0, got {frames.shape} {frames.dtype}")
    if not isinstance(episode.task, str) or not episode.task.strip():
        raise ValueError(f"the task must be non-empty text, got {type(episode.task).__name__} {episode.task!r:.80}")
    arrays = {}
    for key, names, value in (
        ("state", source_cls.state_names, episode.state),
        ("action", source_cls.action_names, episode.action),
    ):
        if not names:
            continue
        if value is None:
            raise ValueError(f"the source declares {key} names {list(names)} but the episode has no {key}")
        value = np.asarray(value, np.float32)
        if value.shape != (len(frames), len(names)):
            raise ValueError(f"{key} has shape {value.shape}, expected {(len(frames), len(names))}")
        if not np.isfinite(value).all():
            raise ValueError(f"{key} has non-finite values")
        arrays[key] = value
    if sorted(episode.images) != sorted(source_cls.extra_image_keys):
        raise ValueError(
            f"the episode has images {sorted(episode.images)}, the source declares {list(source_cls.extra_image_keys)}"
        )
    for key, images in episode.images.items():
        images = np.asarray(images)
        if images.shape[0] != len(frames) or images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
            raise ValueError(f"{key} must be ({len(frames)}, H, W, 3) uint8, got {images.shape} {images.dtype}")
    keep = subsample_indices(len(frames), episode.fps, fps) if abs(episode.fps - fps) > 1e-3 else np.arange(len(frames))
    resized = np.stack([center_crop_resize(frames[i], size) for i in keep])
    return dataclasses.replace(
        episode,
        frames=resized,
        images={
            key: np.stack([center_crop_resize(np.asarray(images)[i], size) for i in keep])
            for key, images in episode.images.items()
        },
        fps=float(fps),
        state=arrays["state"][keep] if "state" in arrays else None,
        action=arrays["action"][keep] if "action" in arrays else None,
    )


def quiet_libraries() -> None:
    """Keep the terminal for the progress bar: no per-episode encoder banners or HF map bars."""
    import logging

    import av
    import datasets

    # We always decode with PyAV, so lerobot's long "could not load libtorchcodec" warning is noise here.
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints its configuration for every episode otherwise
    av.logging.set_level(av.logging.CRITICAL)  # corrupt inputs are reported in the conversion report instead
    datasets.disable_progress_bars()


def read_prepared(source: Source, item: str, fps: int, size: int) -> list[Episode] | SourceError:
    """All episodes of one work item, checked, resampled and resized, or the SourceError that skips the item.

    Every episode is read before any is written, so a bad item leaves nothing behind.
    """
    try:
        return [prepare_episode(episode, type(source), fps, size) for episode in source.read_item(item)]
    except SourceError as error:
        return error
    except Exception as error:  # a reader bug or an unforeseen corruption must not stop the conversion
        return SourceError(item, f"{type(error).__name__}: {error}")


def _read_ahead(source: Source, spec: _PartSpec, depth: int = 2):
    """Yield (item, read_prepared result) in item order while a thread already decodes the next items.

    PyAV decoding and cv2 resizing release the GIL, so reading overlaps with lerobot's writing.
    """
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    items = iter(spec.items)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="read-ahead") as reader:
        pending = deque()
        for item in items:
            pending.append((item, reader.submit(read_prepared, source, item, spec.fps, spec.size)))
            if len(pending) > depth:
                ready_item, future = pending.popleft()
                yield ready_item, future.result()
        while pending:
            ready_item, future = pending.popleft()
            yield ready_item, future.result()


def write_part(
    source: Source, spec: _PartSpec, on_item: Callable[[], None] | None = None, in_worker: bool = False
) -> dict:
    """Write the episodes of `spec.items` as one complete LeRobot dataset in `spec.directory` (atomically).

    Returns the part summary also stored in `<part>/part.json`: provenance records, frames, skipped items.
    `in_worker`: stop when the conversion process that started this worker has died, so an orphan never
    races a resumed run on the same part.
    """
    quiet_libraries()
    with _exclusive_lock(spec.directory.with_name(spec.directory.name + ".lock")):
        # An orphaned worker of a killed run may have been finishing this part: it held the lock until now.
        if (spec.directory / "part.json").is_file():
            return json.loads((spec.directory / "part.json").read_text())
        return _write_part_locked(source, spec, on_item, in_worker)


@contextlib.contextmanager
def _exclusive_lock(path: Path, wait: bool = True):
    """Hold an exclusive flock on `path`; the OS releases it when the holder dies, even by SIGKILL."""
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConversionError(f"another conversion is writing into {path.parent.parent}") from None
        yield


def _write_part_locked(source: Source, spec: _PartSpec, on_item, in_worker: bool) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    source_cls = type(source)
    tmp = spec.directory.with_name(spec.directory.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    parent_pid = os.getppid()
    dataset = None
    records: list[dict] = []
    skipped: list[dict] = []
    frames_written = 0
    for item, episodes_or_error in _read_ahead(source, spec):
        if in_worker and os.getppid() != parent_pid:
            raise SystemExit(1)
        if isinstance(episodes_or_error, SourceError):
            skipped.append({"item": item, "path": episodes_or_error.path, "reason": episodes_or_error.reason})
            episodes_or_error = []
        for episode in episodes_or_error:
            if dataset is None:
                dataset = LeRobotDataset.create(
                    repo_id=spec.repo_id,
                    fps=spec.fps,
                    features=dataset_features(source_cls, spec.size, spec.image_format),
                    root=tmp / "dataset",
                    robot_type=source_cls.robot_type,
                    use_videos=spec.image_format == "video",
                )
            for t in range(len(episode.frames)):
                frame = {IMAGE_KEY: episode.frames[t], "task": episode.task}
                for key, images in episode.images.items():
                    frame[key] = images[t]
                if episode.state is not None:
                    frame[STATE_KEY] = episode.state[t]
                if episode.action is not None:
                    frame[ACTION_KEY] = episode.action[t]
                dataset.add_frame(frame)
            dataset.save_episode()
            frames_written += len(episode.frames)
            records.append(
                {"key": episode.key, "task": episode.task, "length": len(episode.frames), **episode.metadata}
            )
        if on_item is not None:
            on_item()
    if dataset is not None:
        dataset.finalize()
    summary = {
        "index": spec.index,
        "items": len(spec.items),
        "records": records,
        "frames": frames_written,
        "skipped": skipped,
    }
    _write_json_atomic(tmp / "part.json", summary)
    os.replace(tmp, spec.directory)
    return summary


# -- worker processes -----------------------------------------------------------------------------
_worker_source: Source | None = None
_worker_progress = None


def _init_worker(source: Source, progress_queue) -> None:
    global _worker_source, _worker_progress
    _worker_source, _worker_progress = source, progress_queue


def _write_part_in_worker(spec: _PartSpec) -> dict:
    return write_part(_worker_source, spec, on_item=lambda: _worker_progress.put(1), in_worker=True)


# -- planning -------------------------------------------------------------------------------------
def contiguous_shard(items: list[str], num_shards: int, shard_index: int) -> list[str]:
    """Contiguous shard `shard_index` of `num_shards`: shards merged in order give the unsharded item order."""
    bounds = [round(i * len(items) / num_shards) for i in range(num_shards + 1)]
    return items[bounds[shard_index] : bounds[shard_index + 1]]


def _part_bounds(num_items: int, items_per_part: int, workers: int) -> list[tuple[int, int]]:
    # Small conversions are cut finer so every worker gets a part.
    per_part = max(1, min(items_per_part, math.ceil(num_items / workers))) if num_items else 1
    return [(start, min(start + per_part, num_items)) for start in range(0, num_items, per_part)]


def _probe_fps(source: Source, items: Sequence[str]) -> float:
    for item in items:
        try:
            for episode in source.read_item(item):
                return float(episode.fps)
        except SourceError:
            continue
    raise ConversionError("no readable episode to take the frame rate from; pass --fps")


def conversion_fingerprint(source: Source, options: ConvertOptions) -> dict:
    """What determines the content of the output (as saved in JSON); a resume must match it exactly."""
    fingerprint = {
        "source": type(source).name,
        "src": str(Path(source.src).resolve()),
        "source_options": source_option_values(source),
        "size": options.size,
        "fps": options.fps,
        "limit": options.limit,
        "image_format": options.image_format,
        "num_shards": options.num_shards,
        "shard_index": options.shard_index,
        "max_frame_pixels": options.max_frame_pixels,
        "max_episode_mb": options.max_episode_mb,
    }
    return json.loads(json.dumps(fingerprint, default=_json_default))


def _is_dataset_folder(out: Path) -> bool:
    """Whether `out` holds a conversion (finished or not), so `--overwrite` may delete it."""
    return (out / WORK_DIR).exists() or (out / "meta" / "info.json").exists() or (out / "meta" / REPORT_FILE).exists()


def prepare_out(out: Path, options: ConvertOptions) -> ConversionReport | None:
    """Apply the OUT policy; returns the saved report when a resumed conversion is already complete."""
    work = out / WORK_DIR
    if (
        prepare_output_dir(
            out,
            resume=options.resume,
            overwrite=options.overwrite,
            is_ours=_is_dataset_folder,
            what="dataset",
            error=ConversionError,
        )
        != "resume"
    ):
        return None
    if work.exists():
        return None
    report_path = out / "meta" / REPORT_FILE
    if report_path.is_file() and (out / "meta" / "info.json").is_file():
        return ConversionReport.from_dict(json.loads(report_path.read_text()))
    raise ConversionError(f"{out} exists but holds no conversion to resume: pass --overwrite to replace it")


def _check_finished_matches(report: ConversionReport, source: Source, options: ConvertOptions) -> None:
    """Refuse `--resume` into a finished OUT with another source or other options, as for an interrupted one."""
    wanted = conversion_fingerprint(source, options)
    saved = report.fingerprint or {  # reports written before the fingerprint was saved: what they recorded
        "source": report.source,
        "source_options": report.source_options,
        **{key: report.options[key] for key in wanted if key in report.options},
    }
    changed = sorted(key for key in wanted if key in saved and saved[key] != wanted[key])
    if changed:
        raise ConversionError(
            f"cannot resume: the finished conversion in {report.out} used different {', '.join(changed)}"
        )


def _load_or_create_plan(source: Source, work: Path, options: ConvertOptions) -> dict:
    state_path = work / "state.json"
    fingerprint = conversion_fingerprint(source, options)
    try:
        items = list(source.list_items())
    except SourceError as error:
        raise ConversionError(f"cannot read the source: {error}") from error
    if options.limit is not None:
        items = items[: options.limit]
    items_total = len(items)
    items = contiguous_shard(items, options.num_shards, options.shard_index)
    if state_path.is_file():
        state = json.loads(state_path.read_text())
        if state["fingerprint"] != fingerprint:
            changed = sorted(k for k in fingerprint if state["fingerprint"].get(k) != fingerprint[k])
            raise ConversionError(f"cannot resume: the interrupted conversion used different {', '.join(changed)}")
        if state["items"] != items:
            raise ConversionError("cannot resume: the source's files changed since the interrupted conversion")
        return state
    nominal = type(source).fps
    if options.fps is not None and nominal and options.fps > nominal + 1e-6:
        raise ConversionError(
            f"--fps {options.fps:g} is above the source's {nominal:g} fps: frames are only subsampled"
        )
    fps = options.fps if options.fps is not None else (nominal or _probe_fps(source, items))
    if abs(fps - round(fps)) > 1e-6:
        raise ConversionError(f"the source runs at {fps:g} fps; LeRobot needs an integer rate: pass --fps")
    state = {
        "fingerprint": fingerprint,
        "items": items,
        "items_total": items_total,
        "parts": _part_bounds(len(items), options.items_per_part, options.workers),
        "fps": int(round(fps)),
    }
    _write_json_atomic(state_path, state)
    return state


# -- the conversion -------------------------------------------------------------------------------
def convert(source: Source, out: Path, options: ConvertOptions) -> ConversionReport:
    """Convert every work item of `source` into a LeRobot v3 dataset at `out`.

    Bad items are skipped and listed in the report; the report is saved in `out/meta/`.
    Raises ConversionError when the conversion cannot start (bad options, unusable SRC, OUT exists).
    """
    options.validate()
    source.limits = options.decode_limits
    out = Path(out)
    started = time.time()
    finished = prepare_out(out, options)
    if finished is not None:
        _check_finished_matches(finished, source, options)
        return finished
    work = out / WORK_DIR
    resumed = work.exists()
    repo_id = options.repo_id or f"local/{out.resolve().name}"
    report = ConversionReport(
        source=type(source).name,
        src=str(source.src),
        out=str(out),
        repo_id=repo_id,
        options={k: v for k, v in dataclasses.asdict(options).items() if k not in ("resume", "overwrite", "progress")},
        source_options=source_option_values(source),
        resumed=resumed,
    )
    out_existed = out.exists()
    try:
        work.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ConversionError(f"{out} cannot be written: {error.strerror or error}") from None
    with _exclusive_lock(work / "conversion.lock", wait=False):
        if not (work / "assembled").is_dir():
            try:
                state = _load_or_create_plan(source, work, options)
            except ConversionError:
                if not resumed:  # a conversion that could not start leaves OUT as it found it
                    shutil.rmtree(work)
                    if not out_existed:
                        out.rmdir()
                raise
            report.fps, report.items_total, report.parts = state["fps"], state["items_total"], len(state["parts"])
            report.fingerprint = state["fingerprint"]
            specs = [
                _PartSpec(
                    i,
                    state["items"][a:b],
                    work / "parts" / f"part-{i:05d}",
                    repo_id,
                    state["fps"],
                    options.size,
                    options.image_format,
                )
                for i, (a, b) in enumerate(state["parts"])
            ]
            summaries = _run_parts(source, specs, options)
            _assemble(work, summaries, report, started)
        _publish(work, out)
    report = ConversionReport.from_dict(json.loads((out / "meta" / REPORT_FILE).read_text()))
    if options.push_to_hub and report.episodes_written:
        from dataset_builders.hub import push_dataset

        push_dataset(out, report.repo_id, private=options.private)
    return report


def _run_parts(source: Source, specs: list[_PartSpec], options: ConvertOptions) -> list[dict]:
    from tqdm import tqdm

    summaries: dict[int, dict] = {}
    todo = []
    for spec in specs:
        done_file = spec.directory / "part.json"
        if done_file.is_file():
            summaries[spec.index] = json.loads(done_file.read_text())
        else:
            todo.append(spec)
    total = sum(len(s.items) for s in specs)
    bar = tqdm(
        total=total,
        initial=total - sum(len(s.items) for s in todo),
        unit="item",
        desc=f"convert {type(source).name}",
        disable=not options.progress,
    )
    if options.workers == 1 or len(todo) <= 1:
        for spec in todo:
            summaries[spec.index] = write_part(source, spec, on_item=lambda: bar.update(1))
    else:
        summaries.update(_run_parts_in_workers(source, todo, options.workers, bar))
    bar.close()
    return [summaries[spec.index] for spec in specs]


def _run_parts_in_workers(source: Source, todo: list[_PartSpec], workers: int, bar) -> dict[int, dict]:
    import queue
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    progress = spawn_context().Queue()  # handed to the workers at start-up (no manager process to outlive us)
    with spawn_pool(min(workers, len(todo)), _init_worker, (source, progress)) as pool:
        pending = {pool.submit(_write_part_in_worker, spec) for spec in todo}
        results = {}
        while pending:
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            for future in done:
                try:
                    summary = future.result()
                except BrokenProcessPool:  # a worker died (killed, out of memory, or a crash in a decoder)
                    raise ConversionError(
                        "a worker process died while converting; the finished parts are kept: rerun with --resume "
                        "(with --workers 1 to see which item it was)"
                    ) from None
                results[summary["index"]] = summary
            try:
                while True:
                    bar.update(progress.get_nowait())
            except queue.Empty:
                pass
    return results


def _assemble(work: Path, summaries: list[dict], report: ConversionReport, started: float) -> None:
    """Join the finished parts into `work/assembled` with its provenance, report and card."""
    from dataset_builders.card import write_dataset_card

    staging = work / "assembled.tmp"
    shutil.rmtree(staging, ignore_errors=True)
    written = [s for s in summaries if s["records"]]
    report.skipped = [entry for s in summaries for entry in s["skipped"]]
    report.episodes_written = sum(len(s["records"]) for s in written)
    report.frames_written = sum(s["frames"] for s in written)
    if len(written) == 1:
        shutil.copytree(work / "parts" / f"part-{written[0]['index']:05d}" / "dataset", staging)
    elif written:
        from lerobot.datasets.aggregate import aggregate_datasets

        roots = [work / "parts" / f"part-{s['index']:05d}" / "dataset" for s in written]
        aggregate_datasets([report.repo_id] * len(roots), report.repo_id, roots=roots, aggr_root=staging)
    else:
        staging.mkdir(parents=True)
    records = [record for s in written for record in s["records"]]
    meta = staging / "meta"
    meta.mkdir(exist_ok=True)
    with (meta / PROVENANCE_FILE).open("w") as handle:
        for episode_index, record in enumerate(records):
            # the dataset's episode index wins over a source's own (simdata's metadata has its episode number)
            row = {"episode_index": episode_index, **record, **{"episode_index": episode_index}}
            handle.write(json.dumps(row, default=_json_default) + "\n")
    report.elapsed_s = round(time.time() - started, 3)
    report.finished_at = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    report.save(meta / REPORT_FILE)
    if written:
        write_dataset_card(staging, report)
    os.replace(staging, work / "assembled")


def _publish(work: Path, out: Path) -> None:
    """Move the assembled dataset's entries into OUT (each move is atomic; a resume finishes the rest)."""
    assembled = work / "assembled"
    for entry in sorted(assembled.iterdir()):
        target = out / entry.name
        if target.is_dir():
            shutil.rmtree(target)
        os.replace(entry, target)
    shutil.rmtree(work)
