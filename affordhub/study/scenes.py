"""Initial images for a study or the "try the model" page: a folder of images, or simulator evaluation scenes."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".webp")


def read_square_image(source, size: int) -> np.ndarray:
    """Read an image (path or file object) as RGB uint8, centre-cropped and resized to (size, size, 3) like the
    dataset builders do; raises ValueError when it is not a readable image."""
    from PIL import Image, UnidentifiedImageError

    from affordhub.utils.images import center_crop_resize

    try:
        with Image.open(source) as image:
            rgb = np.asarray(image.convert("RGB"))
    except (UnidentifiedImageError, OSError, ValueError) as error:
        reason = error if isinstance(source, (str, Path)) else f"{type(error).__name__}: not an image format PIL reads"
        raise ValueError(f"cannot read the image ({reason})") from None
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
            scenes.append((path.name, read_square_image(path, size)))
        except ValueError as error:
            print(f"warning: skipping {path}: {error}", file=sys.stderr)
    if not scenes:
        raise ValueError(f"{folder}: no readable image ({', '.join(IMAGE_SUFFIXES)})")
    return scenes


def simulator_scenes(count: int, size: int, seed: int = 0) -> list[tuple[str, np.ndarray]]:
    """`count` first observations of the simulator's evaluation scenes (every test goal of every task, seeds
    `seed`, `seed + 1`, ... until there are enough) as (name, (size, size, 3) uint8)."""
    from affordhub.demo import evaluation_scenes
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
