"""Images between the formats in use: uint8 (..., H, W, 3) as datasets, envs and files hold them, float
(..., 3, H, W) in [0, 1] as the models take them; the one centre crop + resize of the builders, training and
inference; image grids for previews and `affordhub sample`.

torch is imported by the functions that take or return tensors, so the dataset builders (numpy only) and the
CLI's `--help` do not load it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    import torch


def to_float(images: np.ndarray | torch.Tensor) -> torch.Tensor:
    """uint8 channels-last images (..., H, W, 3) -> float32 channels-first (..., 3, H, W) in [0, 1]."""
    import torch

    if isinstance(images, np.ndarray):
        array = np.ascontiguousarray(images)
        images = torch.from_numpy(array if array.flags.writeable else array.copy())
    return images.movedim(-1, -3).contiguous().float().div(255)


def to_uint8(image: torch.Tensor) -> np.ndarray:
    """A float (3, H, W) image in [0, 1] -> uint8 (H, W, 3); also batched, (..., 3, H, W) -> (..., H, W, 3)."""
    return (image.detach().float().clamp(0, 1).movedim(-3, -1).cpu().numpy() * 255 + 0.5).astype(np.uint8)


def center_crop_resize(frame: np.ndarray, size: int) -> np.ndarray:
    """Centre-crop an (H, W, 3) frame (uint8, or float32 in [0, 1]) to a square and resize it to (size, size, 3).

    Area interpolation when shrinking (no aliasing on 240p -> 64 px), bilinear when enlarging.
    """
    height, width = frame.shape[:2]
    side = min(height, width)
    top, left = (height - side) // 2, (width - side) // 2
    square = frame[top : top + side, left : left + side]
    if side == size:
        return np.ascontiguousarray(square)
    interpolation = cv2.INTER_AREA if side > size else cv2.INTER_LINEAR
    return cv2.resize(square, (size, size), interpolation=interpolation)


def center_crop_resize_tensor(images: torch.Tensor, size: int) -> torch.Tensor:
    """`center_crop_resize` for tensors (..., 3, H, W): float in [0, 1] out, on the input's device.

    uint8 frames are resized as uint8 (the very bytes the builders write), then scaled to [0, 1]; float frames
    are resized in float. Images already at `size` x `size` are only converted.
    """
    import torch

    if images.ndim < 3 or images.shape[-3] != 3:
        raise ValueError(f"images must be (..., 3, H, W), got shape {tuple(images.shape)}")
    if tuple(images.shape[-2:]) != (size, size):
        frames = images.detach().movedim(-3, -1).reshape(-1, *images.shape[-2:], 3).cpu()
        frames = frames.numpy() if frames.dtype == torch.uint8 else frames.float().numpy()
        resized = np.stack([center_crop_resize(frame, size) for frame in frames])
        images = torch.from_numpy(resized).to(images.device).movedim(-1, -3).reshape(*images.shape[:-3], 3, size, size)
    return images.float() / 255.0 if images.dtype == torch.uint8 else images.float().clamp(0, 1)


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
    from PIL import Image

    grid = image_grid(rows, padding)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(grid).save(path)
    return path
