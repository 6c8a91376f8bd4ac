"""Initial images for a study or the "try the model" page: a folder of images, or simulator evaluation scenes."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
MAX_IMAGE_PIXELS = 50_000_000  # checked on the declared size, before decoding (an upload can claim anything)


def read_square_image(data: bytes, size: int) -> np.ndarray:
    """Decode JPEG / PNG bytes as RGB uint8, centre-cropped and resized to (size, size, 3) like the dataset
    builders do; raises ValueError("cannot read the image (...)") when it is not a decodable, bounded image."""
    from affordhub.utils.images import center_crop_resize
    from dataset_builders.image import decode_image_rgb

    try:
        rgb = decode_image_rgb(data, MAX_IMAGE_PIXELS)  # 16-bit scaled to 8 bits, truncated files refused
    except ValueError as error:
        raise ValueError(f"cannot read the image ({error})") from None
    return center_crop_resize(rgb, size)


def folder_scenes(folder: str | Path, size: int) -> list[tuple[str, np.ndarray]]:
    """Every image in `folder` (sorted by name) as (file name, (size, size, 3) uint8).

    An unreadable file is skipped with a one-line warning naming it; no readable image is an error.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{folder}: no such scene folder")
    scenes = []
    for path in sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
        try:
            scenes.append((path.name, read_square_image(path.read_bytes(), size)))
        except (ValueError, OSError) as error:
            print(f"warning: skipping {path}: {error}", file=sys.stderr)
    if not scenes:
        raise ValueError(f"{folder}: no readable image ({', '.join(IMAGE_SUFFIXES)})")
    return scenes


def simulator_scenes(count: int, size: int, seed: int = 0) -> list[tuple[str, np.ndarray]]:
    """`count` first observations of the simulator's evaluation scenes (every test goal of every task, seeds
    `seed`, `seed + 1`, ... until there are enough) as (name, (size, size, 3) uint8)."""
    from affordhub.evaluation.scenes import evaluation_scenes
    from affordhub.utils.images import to_uint8

    if count < 1:
        raise ValueError(f"--sim-scenes must be >= 1, got {count}")
    scenes, scene_seed = [], seed
    while len(scenes) < count:
        names, images = evaluation_scenes(scene_seed, image_size=size)
        for name, image in zip(names, images):
            pixels = to_uint8(image)
            scenes.append((f"{name} (seed {scene_seed})", pixels))
        scene_seed += 1
    return scenes[:count]
