"""Something-Something-v2 (20BN / Qualcomm) -> episodes: one webm video = one episode.

Both published layouts are read:
- 20BN names: `annotations/something-something-v2-{labels,train,validation,test}.json`
- Qualcomm package: `labels/{labels,train,validation,test}.json` + `labels/test-answers.csv`
with the videos in `20bn-something-something-v2/<id>.webm` (VP9, height 240, variable width, 12 fps).
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affordhub.utils.options import option
from dataset_builders.base import DecodeLimits, Episode, Source, SourceError, register_source, regular_file_in
from dataset_builders.image import check_frame_size

VIDEO_DIR = "20bn-something-something-v2"
SPLITS = ("train", "validation", "test")


@dataclass(frozen=True)
class SSv2Options:
    """Options of the SSv2 source."""

    split: str = option("train", "annotation split to convert", choices=SPLITS)


NOMINAL_FPS = 12


def _strip_brackets(template: str) -> str:
    return template.replace("[", "").replace("]", "")


# A container may declare a little more than its frames cover (rounding, a dropped last frame): what is
# allowed before a video counts as truncated, in frame intervals.
TRUNCATION_TOLERANCE_FRAMES = 3
PLAIN_ID = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*")
NUMBER = re.compile(r"[0-9]{1,18}")  # ASCII digits only: "²" and "٣" pass str.isdigit() but are no ids
MAX_ID_LENGTH = 128
# Real annotation files have no malformed entry; past this many the file is refused before anything is written.
MAX_MALFORMED_ENTRIES = 100
MAX_ANNOTATION_BYTES = 512 * 2**20  # the largest real one, train.json, is about 26 MB


def parse_video_id(value) -> str:
    """The video id `value` (a JSON string or non-negative integer) as the plain name it must be; ValueError if not.

    The one parser of ids, wherever they come from (annotations, test answers, file names): a plain name is
    at most MAX_ID_LENGTH ASCII letters, digits, '_', '-', '.', not starting with '.', so it can be joined to
    the video folder without leaving it.
    """
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 10**18:
        return str(value)
    if isinstance(value, str) and len(value) <= MAX_ID_LENGTH and PLAIN_ID.fullmatch(value):
        return value
    shown = repr(value)[:80] if isinstance(value, str | int) else type(value).__name__
    raise ValueError(
        f"video id {shown} is not a plain name (at most {MAX_ID_LENGTH} ASCII letters, digits, '_', '-', '.')"
    )


def video_id_order(video_id: str) -> tuple:
    """Sort key of ids: numeric ids in numeric order first, then the others by name."""
    return (0, int(video_id), video_id) if NUMBER.fullmatch(video_id) else (1, 0, video_id)


def decode_video(path: Path, limits: DecodeLimits = DecodeLimits()) -> tuple[np.ndarray, float]:
    """Decode every frame of a video with PyAV into (T, H, W, 3) uint8 RGB plus its frame rate.

    The declared frame size and the declared duration are checked against `limits` before decoding (and
    the decoded size while decoding). Raises SourceError for unreadable, oversized, frame-less or truncated
    files; truncated means the frames end earlier than the duration the container declares.
    """
    import av

    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise SourceError(path, "no video stream")
            stream = container.streams.video[0]
            if stream.codec_context is None:
                raise SourceError(path, "no decoder for the video stream's codec")
            width, height = stream.codec_context.width, stream.codec_context.height
            try:
                check_frame_size(width, height, limits.max_frame_pixels)
            except ValueError as error:
                raise SourceError(path, str(error)) from None
            rate = float(stream.average_rate or stream.guessed_rate or 0) or float(NOMINAL_FPS)
            declared_s = container.duration / av.time_base if container.duration and container.duration > 0 else None
            if declared_s is not None:
                limits.check_episode(path, math.ceil(declared_s * rate), height, width)
            # The decoder itself refuses frames larger than the limit, should the bitstream disagree with the container.
            stream.codec_context.options = {"max_pixels": str(limits.max_frame_pixels)}
            stream.thread_type = "AUTO"
            frames, end_s = [], None
            for frame in container.decode(stream):
                if (frame.width, frame.height) != (width, height):
                    raise SourceError(
                        path,
                        f"frame {len(frames)} is {frame.width}x{frame.height}, the stream declares {width}x{height}",
                    )
                limits.check_episode(path, len(frames) + 1, height, width)
                frames.append(frame.to_ndarray(format="rgb24"))
                if frame.time is not None:
                    end_s = frame.time + 1.0 / rate
    except SourceError:
        raise
    except (av.error.FFmpegError, OSError, ValueError) as error:
        raise SourceError(path, f"cannot decode video ({type(error).__name__}: {error})") from error
    if not frames:
        raise SourceError(path, "video has no decodable frames")
    if declared_s is not None and end_s is not None and end_s < declared_s - TRUNCATION_TOLERANCE_FRAMES / rate:
        raise SourceError(
            path,
            f"truncated video: the container declares {declared_s:.2f} s, its {len(frames)} frames end at {end_s:.2f} s",
        )
    return np.stack(frames), rate


def _parse_entry(entry: dict, labels: dict, test_answer: str | None) -> dict:
    """The annotation kept for one video (label, template, its class index, placeholders); ValueError if malformed."""
    label, template, placeholders = (
        entry.get("label"),
        entry.get("template") or test_answer,
        entry.get("placeholders", []),
    )
    for name, value in (("label", label), ("template", template)):
        if value is not None and not isinstance(value, str):
            raise ValueError(f"'{name}' is a {type(value).__name__}, not text")
    if not isinstance(placeholders, list) or not all(isinstance(p, str) for p in placeholders):
        raise ValueError("'placeholders' is not a list of text")
    index = labels.get(_strip_brackets(template)) if template else None
    if index is not None:
        if isinstance(index, str) and NUMBER.fullmatch(index.strip()):
            index = int(index.strip())
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < 10**6:
            raise ValueError(f"labels maps {_strip_brackets(template)!r} to {repr(index)[:80]}, not a class index")
    return {"label": label, "template": template, "template_index": index, "placeholders": list(placeholders)}


@register_source
class SSv2Source(Source):
    """Reads an SSv2 root; work items are video ids of the chosen split (plus videos no split annotates)."""

    name = "ssv2"
    license = "other"
    description = (
        "Something-Something-v2: 220,847 crowd-sourced videos of humans performing 174 template actions "
        "with everyday objects (Goyal et al., ICCV 2017). Licence: 20BN/Qualcomm terms of use (non-commercial)."
    )
    citation = (
        '@inproceedings{goyal2017something, title={The "something something" video database for learning and '
        "evaluating visual common sense}, author={Goyal, Raghav and others}, booktitle={ICCV}, year={2017}}"
    )
    fps = NOMINAL_FPS
    options_class = SSv2Options

    def __init__(self, src: Path, options: SSv2Options | None = None):
        super().__init__(src, options)
        self.split = self.options.split
        self._annotations: dict[str, dict] | None = None
        self._annotated_anywhere: set[str] = set()
        self._bad_entries: dict[str, tuple[Path, str]] = {}  # work item -> (annotation file, why it is skipped)

    def __getstate__(self) -> dict:
        # Worker processes reload the annotations themselves instead of receiving them pickled.
        return {**self.__dict__, "_annotations": None, "_annotated_anywhere": set(), "_bad_entries": {}}

    # -- annotations -------------------------------------------------------------------------
    def _annotation_files(self) -> tuple[dict[str, Path], Path | None]:
        twentybn = self.src / "annotations"
        qualcomm = self.src / "labels"
        if (twentybn / "something-something-v2-labels.json").is_file():
            files = {s: twentybn / f"something-something-v2-{s}.json" for s in (*SPLITS, "labels")}
            return files, None
        if (qualcomm / "labels.json").is_file():
            files = {s: qualcomm / f"{s}.json" for s in (*SPLITS, "labels")}
            answers = qualcomm / "test-answers.csv"
            return files, answers if answers.is_file() else None
        raise SourceError(
            self.src,
            "not an SSv2 root: expected annotations/something-something-v2-labels.json or labels/labels.json",
        )

    def _load_json(self, path: Path, expected: type):
        """A whole annotation file, which must hold a JSON `expected` (dict or list); SourceError otherwise."""
        if not path.exists() and not path.is_symlink():
            raise SourceError(path, "annotation file is missing")
        size = regular_file_in(self.src, path).stat().st_size
        if size > MAX_ANNOTATION_BYTES:
            raise SourceError(
                path, f"annotation file is {size / 2**20:.0f} MiB, above {MAX_ANNOTATION_BYTES // 2**20} MiB"
            )
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise SourceError(path, f"annotation file is not valid JSON ({error})") from None
        except RecursionError:
            raise SourceError(path, "annotation file is not SSv2 JSON: nested too deep") from None
        if not isinstance(data, expected):
            what = {dict: "an object", list: "a list"}[expected]
            raise SourceError(
                path, f"annotation file must hold {what}, found {type(data).__name__ if data is not None else 'null'}"
            )
        return data

    def _load_test_answers(self, path: Path) -> dict[str, str]:
        """`id;Template name` rows of the Qualcomm `test-answers.csv`."""
        size = regular_file_in(self.src, path).stat().st_size
        if size > MAX_ANNOTATION_BYTES:
            raise SourceError(
                path, f"test answers are {size / 2**20:.0f} MiB, above {MAX_ANNOTATION_BYTES // 2**20} MiB"
            )
        try:
            with path.open(newline="", encoding="utf-8") as handle:
                return {row[0]: row[1] for row in csv.reader(handle, delimiter=";") if len(row) >= 2}
        except (UnicodeDecodeError, csv.Error) as error:
            raise SourceError(
                path, f"test answers are not UTF-8 'id;template' text ({type(error).__name__}: {error})"
            ) from None

    def _load_annotations(self) -> dict[str, dict]:
        """Video id -> annotation of the chosen split; an unusable annotation file raises SourceError.

        A single malformed entry (wrong types, an id that is not a plain name, a label index that is not a
        number) does not stop the conversion: its video is skipped with the reason (`_bad_entries`). More than
        MAX_MALFORMED_ENTRIES of them refuse the file as a whole, so nonsense is refused before anything is
        written rather than converted into a million skip records.
        """
        if self._annotations is not None:
            return self._annotations
        files, answers_path = self._annotation_files()
        labels = self._load_json(files["labels"], dict)
        test_answers = self._load_test_answers(answers_path) if answers_path is not None else {}
        by_split: dict[str, dict[str, dict]] = {}
        bad: dict[str, tuple[Path, str]] = {}

        def skip(item: str, reason: str) -> None:
            bad[item] = (files[self.split], reason)
            if len(bad) > MAX_MALFORMED_ENTRIES:  # stop at once: a million of them would only fill memory
                raise SourceError(
                    files[self.split],
                    f"more than {MAX_MALFORMED_ENTRIES} malformed entries: not SSv2 annotations; "
                    f"the first: {next(iter(bad.values()))[1]}",
                )

        for split in SPLITS:
            present = files[split].exists() or files[split].is_symlink()
            entries = self._load_json(files[split], list) if present else []
            by_split[split] = {}
            for position, entry in enumerate(entries):
                video_id = entry.get("id") if isinstance(entry, dict) else None
                if isinstance(video_id, bool) or not isinstance(video_id, str | int):
                    if split == self.split:
                        skip(f"{files[split].name}#{position}", f"entry {position} has no string or integer 'id'")
                    continue
                try:
                    video_id = parse_video_id(video_id)
                except ValueError as error:
                    if split == self.split:  # a string id names its skip; the entry's position names any other
                        named = isinstance(video_id, str) and video_id[:MAX_ID_LENGTH] not in bad
                        skip(
                            video_id[:MAX_ID_LENGTH] if named else f"{files[split].name}#{position}",
                            f"entry {position}: {error}",
                        )
                    continue
                by_split[split][video_id] = entry
        self._annotated_anywhere = {vid for entries in by_split.values() for vid in entries}
        annotations = {}
        for video_id, entry in by_split[self.split].items():
            try:
                annotations[video_id] = _parse_entry(entry, labels, test_answers.get(video_id))
            except ValueError as error:
                skip(video_id, f"entry of video {video_id!r}: {error}")
        self._bad_entries = bad
        self._annotations = annotations
        return annotations

    # -- Source API --------------------------------------------------------------------------
    def list_items(self) -> list[str]:
        annotations = self._load_annotations()
        video_dir = self.src / VIDEO_DIR
        if not video_dir.is_dir():
            raise SourceError(video_dir, "video folder is missing")
        on_disk = {path.stem for path in video_dir.glob("*.webm")}
        orphans = on_disk - self._annotated_anywhere
        items = set(annotations) | orphans | set(self._bad_entries)
        return sorted(items, key=video_id_order)

    def read_item(self, item: str) -> Iterator[Episode]:
        annotations = self._load_annotations()
        if item in self._bad_entries:
            raise SourceError(*self._bad_entries[item])
        try:  # ids are joined to the video folder: `../../elsewhere/7` would read a video outside SRC
            parse_video_id(item)
        except ValueError as error:
            raise SourceError(self.src / VIDEO_DIR, str(error)) from None
        path = self.src / VIDEO_DIR / f"{item}.webm"
        if item not in annotations:
            raise SourceError(path, "video has no annotation entry in any split")
        if not path.exists() and not path.is_symlink():
            raise SourceError(path, f"annotated video of the {self.split} split is missing")
        frames, rate = decode_video(self.source_file(path.relative_to(self.src)), self.limits)
        annotation = annotations[item]
        task = annotation["label"] or (
            _strip_brackets(annotation["template"])
            if annotation["template"]
            else "unlabelled something-something-v2 video"
        )
        yield Episode(
            key=f"ssv2/{item}",
            frames=frames,
            fps=rate,
            task=task,
            metadata={
                "source": self.name,
                "source_file": str(path.relative_to(self.src)),
                "video_id": item,
                "split": self.split,
                **annotation,
            },
        )
