"""Something-Something-v2 (20BN / Qualcomm) -> episodes: one webm video = one episode.

Both published layouts are read:
- 20BN names: `annotations/something-something-v2-{labels,train,validation,test}.json`
- Qualcomm package: `labels/{labels,train,validation,test}.json` + `labels/test-answers.csv`
with the videos in `20bn-something-something-v2/<id>.webm` (VP9, height 240, variable width, 12 fps).
"""

from __future__ import annotations

import argparse
import csv
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from dataset_builders.base import Episode, Source, SourceError, register_source

VIDEO_DIR = "20bn-something-something-v2"
SPLITS = ("train", "validation", "test")
NOMINAL_FPS = 12


def _strip_brackets(template: str) -> str:
    return template.replace("[", "").replace("]", "")


def decode_video(path: Path) -> tuple[np.ndarray, float]:
    """Decode every frame of a video with PyAV into (T, H, W, 3) uint8 RGB plus its frame rate.

    Raises SourceError for unreadable, truncated-to-nothing or frame-less files.
    """
    import av

    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise SourceError(path, "no video stream")
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            rate = float(stream.average_rate or stream.guessed_rate or 0) or float(NOMINAL_FPS)
            frames = [frame.to_ndarray(format="rgb24") for frame in container.decode(stream)]
    except SourceError:
        raise
    except (av.error.FFmpegError, OSError, ValueError) as error:
        raise SourceError(path, f"cannot decode video ({type(error).__name__}: {error})") from error
    if not frames:
        raise SourceError(path, "video has no decodable frames")
    if len({frame.shape for frame in frames}) != 1:
        raise SourceError(path, "frame size changes inside the video")
    return np.stack(frames), rate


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
        "@inproceedings{goyal2017something, title={The \"something something\" video database for learning and "
        "evaluating visual common sense}, author={Goyal, Raghav and others}, booktitle={ICCV}, year={2017}}"
    )
    fps = NOMINAL_FPS

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--split", choices=SPLITS, default="train", help="annotation split to convert")

    def __init__(self, src: Path, args: argparse.Namespace):
        super().__init__(src, args)
        self.split = getattr(args, "split", "train")
        self._annotations: dict[str, dict] | None = None
        self._annotated_anywhere: set[str] = set()

    def __getstate__(self) -> dict:
        # Worker processes reload the annotations themselves instead of receiving them pickled.
        return {**self.__dict__, "_annotations": None, "_annotated_anywhere": set()}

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

    @staticmethod
    def _load_json(path: Path):
        try:
            return json.loads(path.read_text())
        except FileNotFoundError:
            raise SourceError(path, "annotation file is missing") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise SourceError(path, f"annotation file is not valid JSON ({error})") from error

    def _load_annotations(self) -> dict[str, dict]:
        if self._annotations is not None:
            return self._annotations
        files, answers_path = self._annotation_files()
        labels = self._load_json(files["labels"])
        test_answers: dict[str, str] = {}
        if answers_path is not None:
            with answers_path.open(newline="") as handle:
                test_answers = {row[0]: row[1] for row in csv.reader(handle, delimiter=";") if len(row) >= 2}
        by_split: dict[str, dict[str, dict]] = {}
        for split in SPLITS:
            entries = self._load_json(files[split]) if files[split].is_file() else []
            by_split[split] = {str(entry["id"]): entry for entry in entries if isinstance(entry, dict) and "id" in entry}
        self._annotated_anywhere = {vid for entries in by_split.values() for vid in entries}
        annotations = {}
        for video_id, entry in by_split[self.split].items():
            template = entry.get("template") or test_answers.get(video_id)
            index = labels.get(_strip_brackets(template)) if template else None
            annotations[video_id] = {
                "label": entry.get("label"),
                "template": template,
                "template_index": int(index) if index is not None else None,
                "placeholders": list(entry.get("placeholders", [])),
            }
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
        return sorted(set(annotations) | orphans, key=lambda vid: (not vid.isdigit(), int(vid) if vid.isdigit() else 0, vid))

    def read_item(self, item: str) -> Iterator[Episode]:
        annotations = self._load_annotations()
        path = self.src / VIDEO_DIR / f"{item}.webm"
        if item not in annotations:
            raise SourceError(path, "video has no annotation entry in any split")
        if not path.is_file():
            raise SourceError(path, f"annotated video of the {self.split} split is missing")
        frames, rate = decode_video(path)
        annotation = annotations[item]
        task = annotation["label"] or (
            _strip_brackets(annotation["template"]) if annotation["template"] else "unlabelled something-something-v2 video"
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
