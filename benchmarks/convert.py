"""Throughput of `affordhub convert ssv2` against decoding the same webm files with PyAV alone.

Writes a synthetic SSv2 root (VP9, 12 fps, height 240, widths 320-428, textured moving scenes so
the decoder has real work), then measures, in one run:
  decode-only   PyAV decode of every video to RGB arrays (the floor any converter pays),
  convert x1    `dataset_builders.writer.convert` with 1 worker (decode, resize, LeRobot write),
  convert x2    the same with 2 workers,
and prints frames per second and the ratios. Usage:

    .venv/bin/python benchmarks/convert.py [--videos 160] [--frames 45] [--size 64]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dataset_builders.samples import make_ssv2_sample, write_vp9_webm  # noqa: E402
from dataset_builders.ssv2 import VIDEO_DIR, SSv2Source, decode_video  # noqa: E402
from dataset_builders.writer import ConvertOptions, convert  # noqa: E402


def textured_clip(height: int, width: int, num_frames: int, seed: int) -> np.ndarray:
    """A moving textured scene: a noise backdrop panning one pixel per frame plus a sliding block."""
    rng = np.random.default_rng(seed)
    backdrop = rng.integers(40, 200, (height, width + num_frames, 3), dtype=np.uint8)
    frames = np.empty((num_frames, height, width, 3), np.uint8)
    for t in range(num_frames):
        frame = backdrop[:, t : t + width].copy()
        x = int(t * (width - 60) / max(1, num_frames - 1))
        frame[90:150, x : x + 60] = (220, 30, 30)
        frames[t] = frame
    return frames


def make_root(root: Path, num_videos: int, num_frames: int) -> Path:
    make_ssv2_sample(root, num_videos=num_videos, layout="20bn", num_frames=2)
    widths = [320, 352, 428, 400]
    for index in range(num_videos):
        clip = textured_clip(240, widths[index % len(widths)], num_frames, seed=index)
        write_vp9_webm(root / VIDEO_DIR / f"{index + 1}.webm", clip, fps=12)
    # every video in the train split, so convert and decode-only see the same files
    annotations = root / "annotations"
    entries = [{"id": str(i + 1), "label": "pushing a red block", "template": "Pushing [something] from left to right", "placeholders": ["a red block"]} for i in range(num_videos)]
    (annotations / "something-something-v2-train.json").write_text(json.dumps(entries))
    for split in ("validation", "test"):
        (annotations / f"something-something-v2-{split}.json").write_text("[]")
    return root


def decode_only(root: Path, num_videos: int) -> tuple[int, float]:
    start, frames = time.perf_counter(), 0
    for index in range(num_videos):
        decoded, _ = decode_video(root / VIDEO_DIR / f"{index + 1}.webm")
        frames += len(decoded)
    return frames, time.perf_counter() - start


def convert_run(root: Path, out: Path, workers: int, size: int) -> tuple[int, float]:
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    report = convert(SSv2Source(root), out, ConvertOptions(size=size, workers=workers, progress=False))
    return report.frames_written, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--videos", type=int, default=160)
    parser.add_argument("--frames", type=int, default=45)
    parser.add_argument("--size", type=int, default=64)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = make_root(Path(tmp) / "ssv2", args.videos, args.frames)
        convert_run(root, Path(tmp) / "warmup", 1, args.size)  # imports lerobot and warms the file cache
        decoded, decode_s = decode_only(root, args.videos)
        written1, convert1_s = convert_run(root, Path(tmp) / "out1", 1, args.size)
        written2, convert2_s = convert_run(root, Path(tmp) / "out2", 2, args.size)
    assert decoded == written1 == written2, (decoded, written1, written2)
    decode_fps, fps1, fps2 = decoded / decode_s, written1 / convert1_s, written2 / convert2_s
    print(f"{args.videos} SSv2-format videos, {decoded} frames (240p VP9 -> {args.size}px LeRobot video dataset)")
    print(f"decode-only (PyAV) : {decode_fps:8.1f} frames/s")
    print(f"convert, 1 worker  : {fps1:8.1f} frames/s   ratio to decode-only {fps1 / decode_fps:.2f}  (target >= 0.50)")
    print(f"convert, 2 workers : {fps2:8.1f} frames/s   speed-up over 1 worker {fps2 / fps1:.2f}x  (target >= 1.60)")


if __name__ == "__main__":
    main()
