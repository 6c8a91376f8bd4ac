"""Shared helpers for the builder tests (no tests here): read a converted dataset back and check colours."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def open_dataset(root: Path):
    """The converted dataset as lerobot reads it, offline, decoding with PyAV."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"local/{Path(root).name}", root=root, video_backend="pyav")


def episode_frames(dataset, episode_index: int) -> np.ndarray:
    """(T, H, W, 3) uint8 RGB frames of one episode, read through `LeRobotDataset.__getitem__`."""
    episode = dataset.meta.episodes[episode_index]
    frames = [
        dataset[i]["observation.image"] for i in range(episode["dataset_from_index"], episode["dataset_to_index"])
    ]
    return np.stack([np.rint(frame.permute(1, 2, 0).numpy() * 255).astype(np.uint8) for frame in frames])


def dominant_colour(frame: np.ndarray, rows: slice, cols: slice) -> str:
    """'red', 'green', 'blue' or 'grey': which channel clearly dominates the mean colour of a region."""
    mean = frame[rows, cols].reshape(-1, 3).mean(axis=0)
    channel = int(np.argmax(mean))
    if mean[channel] - np.sort(mean)[-2] < 40:
        return "grey"
    return ("red", "green", "blue")[channel]


def assert_scene_layout(frames: np.ndarray) -> None:
    """Check a converted `samples.draw_scene` clip: blue top-right, green bottom-left, red moving left -> right."""
    size = frames.shape[1]
    q = size // 8
    corner_top, corner_bottom = slice(q // 2 + 1, q + q // 2 + 1), slice(size - q - q // 2 - 1, size - q // 2 - 1)
    left, right = slice(q // 2 + 1, q + q // 2 + 1), slice(size - q - q // 2 - 1, size - q // 2 - 1)
    middle = slice(size // 2 - q // 2, size // 2 + q // 2)
    for frame in (frames[0], frames[-1]):
        assert dominant_colour(frame, corner_top, right) == "blue"
        assert dominant_colour(frame, corner_bottom, left) == "green"
    assert dominant_colour(frames[0], middle, left) == "red"
    assert dominant_colour(frames[0], middle, right) == "grey"
    assert dominant_colour(frames[-1], middle, right) == "red"
    assert dominant_colour(frames[-1], middle, left) == "grey"


def dataset_content(root: Path) -> dict:
    """Everything a user reads from a converted dataset, in comparable form: metadata, every frame's
    values (images decoded), tasks, and the provenance table. Two runs that must give 'exactly the
    same dataset' must give equal `dataset_content`."""
    import json

    dataset = open_dataset(root)
    info = json.loads((Path(root) / "meta" / "info.json").read_text())
    features = {key: {k: v for k, v in spec.items() if k != "info"} for key, spec in info["features"].items()}
    frames = []
    for i in range(len(dataset)):
        item = dataset[i]
        row = {
            key: (value.numpy().tolist() if hasattr(value, "numpy") and key != "observation.image" else value)
            for key, value in item.items()
            if key != "observation.image"
        }
        row["image"] = np.rint(item["observation.image"].numpy() * 255).astype(np.uint8).tobytes()
        frames.append(row)
    provenance = (Path(root) / "meta" / "provenance.jsonl").read_text().splitlines()
    episodes = [(ep["episode_index"], ep["length"], list(ep["tasks"])) for ep in dataset.meta.episodes]
    return {
        "fps": info["fps"],
        "totals": (info["total_episodes"], info["total_frames"], info["total_tasks"]),
        "features": features,
        "episodes": episodes,
        "frames": frames,
        "provenance": [json.loads(line) for line in provenance],
    }
