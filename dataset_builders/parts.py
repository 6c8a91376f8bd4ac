"""One part of a conversion: a contiguous run of work items written as a complete LeRobot dataset.

A part is read item by item (`read_prepared`: checked, resampled, centre-cropped and resized, a bad item
becomes a skip entry), written with lerobot's own `LeRobotDataset.create` / `add_frame` / `save_episode` /
`finalize` into `parts/part-NNNNN.tmp/`, and renamed to `parts/part-NNNNN/` with its summary `part.json`
when done. A per-part lock keeps an orphaned worker of a killed run from racing a resumed one, and a per-part
journal (`ReadingJournal`) lets a resumed run skip, by name, the item an earlier run died reading.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affordhub.keys import ACTION, OBS_IMAGE, OBS_STATE
from affordhub.utils.images import center_crop_resize
from dataset_builders.base import Episode, Source, SourceError
from dataset_builders.conversion import ConversionError, save_json
from dataset_builders.image import subsample_indices

IMAGE_KEY, STATE_KEY, ACTION_KEY = OBS_IMAGE, OBS_STATE, ACTION  # the schema every source writes (lerobot's keys)
PART_SUMMARY = "part.json"


@dataclass
class PartSpec:
    """Everything a worker needs to write one part."""

    index: int
    items: list[str]
    directory: Path
    repo_id: str
    fps: int
    size: int
    image_format: str

    @property
    def summary_file(self) -> Path:
        """`<part>/part.json`: present once the part is complete."""
        return self.directory / PART_SUMMARY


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


class ReadingJournal:
    """`part-NNNNN.reading`, next to the part: one JSON line when an item's reading starts and one when it ends, and
    Python's fatal-error report (`faulthandler`: a segfault, an abort, a bus error) if the process dies of one.

    An item whose reading started in an earlier run, never ended, and was followed by a fatal-error report crashed
    its reader: `read` then skips it by name instead of crashing on it again, so a `--resume` converts every other
    item. A process that was killed (SIGKILL leaves no report) re-reads its item. The journal lives outside the
    part's staging folder, which each run starts afresh, and is removed once the part is complete. Use it as a
    context manager: the fatal-error report is written into it while it is open.
    """

    def __init__(self, path: Path):
        self.path = path
        self.died_reading: set[str] = set()
        reading: dict[str, None] = {}
        if path.is_file():
            for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
                if line.startswith("Fatal Python error"):
                    self.died_reading.update(reading)
                    continue
                with contextlib.suppress(ValueError, TypeError, AttributeError):  # a report's other lines
                    ((event, item),) = json.loads(line).items()
                    if event == "run":  # a new run: what an earlier one left open was killed, not crashed
                        reading.clear()
                    elif event == "start":
                        reading[item] = None
                    else:
                        reading.pop(item, None)
        self._handle = None
        self._reported_before = False

    def __enter__(self) -> ReadingJournal:
        import faulthandler

        self._handle = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 (closed by __exit__)
        self._reported_before = faulthandler.is_enabled()
        faulthandler.enable(file=self._handle, all_threads=True)
        self._write("run", str(os.getpid()))
        return self

    def __exit__(self, *exc_info) -> None:
        import faulthandler
        import sys

        faulthandler.disable()
        if self._reported_before:
            with contextlib.suppress(AttributeError, ValueError, OSError):  # a stderr without a file descriptor
                faulthandler.enable(file=sys.__stderr__)
        self._handle.close()

    def _write(self, event: str, item: str) -> None:
        self._handle.write(json.dumps({event: item}) + "\n")
        self._handle.flush()  # in the kernel's cache: it outlives the death of this process

    def read(self, source: Source, item: str, fps: int, size: int) -> list[Episode] | SourceError:
        """`read_prepared`, journaled; an item whose reader crashed in an earlier run becomes a SourceError unread."""
        if item in self.died_reading:
            return SourceError(
                item,
                "an earlier run of this conversion crashed while reading it (a fatal error in its reader or "
                "decoder): skipped so that the other items convert; convert it alone to retry",
            )
        self._write("start", item)
        result = read_prepared(source, item, fps, size)
        self._write("end", item)
        return result

    def remove(self) -> None:
        """Delete the journal (the part is complete)."""
        self.path.unlink(missing_ok=True)


def _read_ahead(source: Source, spec: PartSpec, journal: ReadingJournal, depth: int = 2):
    """Yield (item, read_prepared result) in item order while a thread already decodes the next items.

    PyAV decoding and cv2 resizing release the GIL, so reading overlaps with lerobot's writing.
    """
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    items = iter(spec.items)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="read-ahead") as reader:
        pending = deque()
        for item in items:
            pending.append((item, reader.submit(journal.read, source, item, spec.fps, spec.size)))
            if len(pending) > depth:
                ready_item, future = pending.popleft()
                yield ready_item, future.result()
        while pending:
            ready_item, future = pending.popleft()
            yield ready_item, future.result()


@contextlib.contextmanager
def exclusive_lock(path: Path, wait: bool = True):
    """Hold an exclusive flock on `path`; the OS releases it when the holder dies, even by SIGKILL.

    With `wait=False` a lock held by another process raises ConversionError (naming the conversion's OUT,
    `path`'s grandparent) instead of waiting.
    """
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConversionError(f"another conversion is writing into {path.parent.parent}") from None
        yield


def write_part(
    source: Source,
    spec: PartSpec,
    on_item: Callable[[], None] | None = None,
    in_worker: bool = False,
    encoder_threads: int | None = None,
) -> dict:
    """Write the episodes of `spec.items` as one complete LeRobot dataset in `spec.directory` (atomically).

    Returns the part summary also stored in `<part>/part.json`: provenance records, frames, skipped items.
    `in_worker`: stop when the conversion process that started this worker has died, so an orphan never
    races a resumed run on the same part.
    """
    quiet_libraries()
    with exclusive_lock(spec.directory.with_name(spec.directory.name + ".lock")):
        # An orphaned worker of a killed run may have been finishing this part: it held the lock until now.
        if spec.summary_file.is_file():
            return json.loads(spec.summary_file.read_text())
        with ReadingJournal(spec.directory.with_name(spec.directory.name + ".reading")) as journal:
            return _write_part_locked(source, spec, on_item, in_worker, journal, encoder_threads)


def _write_part_locked(
    source: Source, spec: PartSpec, on_item, in_worker: bool, journal: ReadingJournal, encoder_threads: int | None
) -> dict:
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
    for item, episodes_or_error in _read_ahead(source, spec, journal):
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
                    encoder_threads=encoder_threads,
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
    save_json(tmp / PART_SUMMARY, summary)
    os.replace(tmp, spec.directory)
    journal.remove()
    return summary
