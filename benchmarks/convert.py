"""Throughput of `affordhub convert ssv2` against the plain LeRobot porting loop a user would write.

Writes a synthetic SSv2 root (VP9, 12 fps, height 240, widths 320-428, textured moving scenes so
the decoder has real work), then measures, in one run on the same clips:
  decode-only      PyAV decode of every video to RGB arrays (the floor any converter pays),
  lerobot write    lerobot's own cost: `LeRobotDataset.create / add_frame / save_episode / finalize`
                   on frames decoded and resized beforehand (not timed),
  plain loop       the peer: one process decoding with PyAV, centre crop + resize, then the same lerobot
                   calls, one clip after the other (as lerobot's `examples/port_datasets/` do),
  convert x1       `dataset_builders.writer.convert` with 1 worker (decode, resize, LeRobot write),
  convert x2       the same with 2 worker processes,
  local x2         the datatrove pipeline (`--executor local --tasks 2`): 2 ranks + aggregation,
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

from affordhub.utils.images import center_crop_resize  # noqa: E402
from dataset_builders.distributed import ExecutorOptions, run_pipeline  # noqa: E402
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
    entries = [
        {
            "id": str(i + 1),
            "label": "pushing a red block",
            "template": "Pushing [something] from left to right",
            "placeholders": ["a red block"],
        }
        for i in range(num_videos)
    ]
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


def _features(size: int) -> dict:
    return {"observation.image": {"dtype": "video", "shape": (size, size, 3), "names": ["height", "width", "channels"]}}


def plain_loop(root: Path, out: Path, num_videos: int, size: int) -> tuple[int, float]:
    """The peer: PyAV decode, centre crop + resize, LeRobotDataset.create / add_frame / save_episode / finalize."""
    import av
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    shutil.rmtree(out, ignore_errors=True)
    start, frames = time.perf_counter(), 0
    dataset = LeRobotDataset.create(repo_id="local/plain", fps=12, features=_features(size), root=out, use_videos=True)
    for index in range(num_videos):
        with av.open(str(root / VIDEO_DIR / f"{index + 1}.webm")) as container:
            for frame in container.decode(video=0):
                image = center_crop_resize(frame.to_ndarray(format="rgb24"), size)
                dataset.add_frame({"observation.image": image, "task": "Pushing something from left to right"})
                frames += 1
        dataset.save_episode()
    dataset.finalize()
    return frames, time.perf_counter() - start


def write_only(root: Path, out: Path, num_videos: int, size: int) -> tuple[int, float]:
    """lerobot's own cost: the same lerobot calls on clips decoded and resized before the clock starts."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    clips = [
        np.stack([center_crop_resize(f, size) for f in decode_video(root / VIDEO_DIR / f"{i + 1}.webm")[0]])
        for i in range(num_videos)
    ]
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    dataset = LeRobotDataset.create(repo_id="local/write", fps=12, features=_features(size), root=out, use_videos=True)
    for clip in clips:
        for image in clip:
            dataset.add_frame({"observation.image": image, "task": "Pushing something from left to right"})
        dataset.save_episode()
    dataset.finalize()
    return sum(len(c) for c in clips), time.perf_counter() - start


def convert_run(root: Path, out: Path, workers: int, size: int, tasks: int = 0) -> tuple[int, float, int]:
    """affordhub: `convert` with `workers` processes, or the local datatrove pipeline with `tasks` ranks; returns
    frames, seconds and the processes that ran at once (fewer than asked for when fewer cores are free)."""
    shutil.rmtree(out, ignore_errors=True)
    source, options = SSv2Source(root), ConvertOptions(size=size, workers=workers, progress=False)
    start = time.perf_counter()
    report = (
        run_pipeline(source, out, options, ExecutorOptions(tasks=tasks)) if tasks else convert(source, out, options)
    )
    return report.frames_written, time.perf_counter() - start, report.workers_used


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--videos", type=int, default=160)
    parser.add_argument("--frames", type=int, default=45)
    parser.add_argument("--size", type=int, default=64)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = make_root(Path(tmp) / "ssv2", args.videos, args.frames)
        convert_run(root, Path(tmp) / "warmup", 1, args.size)  # imports lerobot and warms the file cache
        runs = {
            "decode-only (PyAV)": decode_only(root, args.videos),
            "lerobot write only": write_only(root, Path(tmp) / "write", args.videos, args.size),
            "plain LeRobot loop": plain_loop(root, Path(tmp) / "plain", args.videos, args.size),
        }
        affordhub = {
            "affordhub, 1 worker": convert_run(root, Path(tmp) / "out1", 1, args.size),
            "affordhub, 2 workers": convert_run(root, Path(tmp) / "out2", 2, args.size),
            "affordhub, local x2 tasks": convert_run(root, Path(tmp) / "local2", 1, args.size, tasks=2),
        }
    runs.update({name: (count, seconds) for name, (count, seconds, _) in affordhub.items()})
    ran = {name: used for name, (_, _, used) in affordhub.items()}
    frames = {name: count for name, (count, _) in runs.items()}
    assert len(set(frames.values())) == 1, frames
    fps = {name: count / seconds for name, (count, seconds) in runs.items()}
    decode, write, plain, one = (
        fps["decode-only (PyAV)"],
        fps["lerobot write only"],
        fps["plain LeRobot loop"],
        fps["affordhub, 1 worker"],
    )
    print(
        f"{args.videos} SSv2-format videos, {frames['decode-only (PyAV)']} frames (240p VP9 -> {args.size}px LeRobot AV1 video dataset)"
    )
    print(f"{'':28s}{'frames/s':>9s}  {'x decode-only':>13s}  {'x plain loop':>12s}")
    for name, rate in fps.items():
        print(f"{name:28s}{rate:9.1f}  {rate / decode:13.2f}  {rate / plain:12.2f}")
    floor = min(decode, write)
    print(f"affordhub 1 worker / plain loop        {one / plain:.2f}x  (target >= 1.3x)")
    print(f"affordhub 1 worker / min(decode, write) {one / floor:.2f}  (target >= 0.9: decoding hidden behind writing)")
    gap, lerobot_part = 1e3 / one - 1e3 / decode, max(0.0, 1e3 / write - 1e3 / decode)
    print(
        f"gap to decode-only at 1 worker: {gap:.2f} ms/frame, of which lerobot's writer {lerobot_part:.2f} "
        f"(write-only - decode-only) and affordhub {gap - lerobot_part:.2f}"
    )
    print(
        f"local x2 tasks / 1 worker               {fps['affordhub, local x2 tasks'] / one:.2f}x  (target >= 1.6x = 0.8 x 2 on 2 free cores; "
        f"{ran['affordhub, local x2 tasks']} ran at once)"
    )
    print(
        f"2 workers / 1 worker                    {fps['affordhub, 2 workers'] / one:.2f}x  "
        f"({ran['affordhub, 2 workers']} ran at once: at most one per free core)"
    )


if __name__ == "__main__":
    main()
