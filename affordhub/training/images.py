"""Image grids for training previews and the `affordhub sample` CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from PIL import Image


def to_uint8(image: torch.Tensor) -> np.ndarray:
    """A float (3, H, W) image in [0, 1] -> uint8 (H, W, 3); also batched, (..., 3, H, W) -> (..., H, W, 3)."""
    return (image.detach().float().clamp(0, 1).movedim(-3, -1).cpu().numpy() * 255 + 0.5).astype(np.uint8)


def image_grid(rows: torch.Tensor, padding: int = 2) -> np.ndarray:
    """A grid of images (R, C, 3, H, W) in [0, 1] as one uint8 (height, width, 3) image, white padding between cells."""
    rows = rows.detach().float().cpu()
    r, c, _, h, w = rows.shape
    grid = np.full((r * (h + padding) + padding, c * (w + padding) + padding, 3), 255, np.uint8)
    for i in range(r):
        for j in range(c):
            y, x = padding + i * (h + padding), padding + j * (w + padding)
            grid[y : y + h, x : x + w] = to_uint8(rows[i, j])
    return grid


def save_image_grid(rows: torch.Tensor, path: str | Path, padding: int = 2) -> Path:
    """Write a grid of images (R, C, 3, H, W) in [0, 1] as a PNG (white padding between cells)."""
    grid = image_grid(rows, padding)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(grid).save(path)
    return path
