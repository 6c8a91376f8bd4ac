"""lerobot's video decoding: torchcodec against PyAV, on a small LeRobot v3 video dataset generated here.

The dataset: `--episodes` episodes of `--frames` frames at `--size` x `--size` and 10 fps (a coloured square
moving over a gradient, so the video codec has real motion to encode), written by `LeRobotDataset.create` /
`add_frame` / `save_episode` with lerobot's default encoder. Each backend then reads every frame through
`LeRobotDataset(..., video_backend=B)[i]`, in index order and in a shuffled order (what a training loader
asks for), `--repeats` times; the best pass of each is reported as frames/s, with the ratio torchcodec / PyAV.

torchcodec needs the system's FFmpeg libraries (4 to 7; on Debian `apt-get install ffmpeg`), PyAV brings its
own. Figures depend on the machine and on what else runs on it: the load average is printed with them.

    python benchmarks/video_decode.py [--episodes 4 --frames 60 --size 96 --repeats 3]
"""

from __future__ import annotations

import argparse
import os
import random
import tempfile
import time
from pathlib import Path

import numpy as np

BACKENDS = ("torchcodec", "pyav")
FPS = 10


def moving_square_frames(frames: int, size: int, seed: int) -> np.ndarray:
    """(frames, size, size, 3) uint8: a gradient background with a square moving across it."""
    rng = np.random.default_rng(seed)
    ramp = np.linspace(40, 200, size, dtype=np.float32)
    background = np.stack(
        [ramp[None, :].repeat(size, 0), ramp[:, None].repeat(size, 1), np.full((size, size), 120)], -1
    )
    side = size // 5
    start, velocity = rng.integers(0, size - side, 2), rng.integers(1, 4, 2)
    colour = rng.integers(0, 256, 3)
    video = np.empty((frames, size, size, 3), np.uint8)
    for t in range(frames):
        y, x = np.abs((start + velocity * t) % (2 * (size - side)) - (size - side))
        frame = background.copy()
        frame[y : y + side, x : x + side] = colour
        video[t] = frame.astype(np.uint8)
    return video


def write_dataset(root: Path, episodes: int, frames: int, size: int) -> Path:
    """A LeRobot v3 dataset with one video camera and a state vector, written with lerobot's own writer."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "observation.image": {"dtype": "video", "shape": (size, size, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (2,), "names": ["x", "y"]},
    }
    dataset = LeRobotDataset.create("local/video_decode", FPS, features, root=root, use_videos=True)
    for episode in range(episodes):
        for t, frame in enumerate(moving_square_frames(frames, size, seed=episode)):
            dataset.add_frame(
                {"observation.image": frame, "observation.state": np.array([t, episode], np.float32), "task": "move"}
            )
        dataset.save_episode()
    dataset.finalize()
    return root


def frames_per_second(root: Path, backend: str, order: list[int]) -> float:
    """Frames/s of reading the dataset's items in `order` with `backend` (a fresh dataset object each pass)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/video_decode", root=root, video_backend=backend)
    dataset[order[0]]  # open the files once, outside the timing
    started = time.perf_counter()
    for index in order:
        image = dataset[index]["observation.image"]
    seconds = time.perf_counter() - started
    assert image.shape[-2:] == dataset.meta.features["observation.image"]["shape"][:2]
    return len(order) / seconds


def main() -> None:
    """Write the dataset, time both backends in both orders, print frames/s and the ratio."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--size", type=int, default=96)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    import torch
    import torchcodec  # fails here, with torchcodec's own message, when the FFmpeg libraries are missing
    from torchcodec.decoders import VideoDecoder  # noqa: F401  (loads the FFmpeg libraries)

    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        root = write_dataset(Path(folder) / "dataset", args.episodes, args.frames, args.size)
        total = args.episodes * args.frames
        print(
            f"dataset: {args.episodes} episodes x {args.frames} frames of {args.size}x{args.size} at {FPS} fps "
            f"written in {time.perf_counter() - started:.1f} s; torchcodec {torchcodec.__version__}, "
            f"torch threads {torch.get_num_threads()}, load average {os.getloadavg()[0]:.2f}"
        )
        shuffled = list(range(total))
        random.Random(0).shuffle(shuffled)
        for name, order in (("index order", list(range(total))), ("shuffled", shuffled)):
            best = {b: max(frames_per_second(root, b, order) for _ in range(args.repeats)) for b in BACKENDS}
            print(
                f"{name:<12} torchcodec {best['torchcodec']:7.1f} frames/s   pyav {best['pyav']:7.1f} frames/s   "
                f"torchcodec / pyav {best['torchcodec'] / best['pyav']:.2f}   (best of {args.repeats}, "
                f"load average {os.getloadavg()[0]:.2f})",
                flush=True,
            )


if __name__ == "__main__":
    main()
