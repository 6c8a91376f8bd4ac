"""Image operations shared by every source: the paper's square RGB frames."""

from __future__ import annotations

import numpy as np


def center_crop_resize(frame: np.ndarray, size: int) -> np.ndarray:
    """Centre-crop an (H, W, 3) uint8 frame to a square and resize it to (size, size, 3).

    Area interpolation when shrinking (no aliasing on 240p -> 64 px), bilinear when enlarging.
    """
    import cv2

    height, width = frame.shape[:2]
    side = min(height, width)
    top, left = (height - side) // 2, (width - side) // 2
    square = frame[top : top + side, left : left + side]
    if side == size:
        return np.ascontiguousarray(square)
    interpolation = cv2.INTER_AREA if side > size else cv2.INTER_LINEAR
    return cv2.resize(square, (size, size), interpolation=interpolation)


def subsample_indices(num_frames: int, source_fps: float, target_fps: float) -> np.ndarray:
    """Indices of the frames kept when a `source_fps` clip is resampled to `target_fps` (<= source_fps)."""
    if target_fps > source_fps + 1e-6:
        raise ValueError(f"cannot raise the frame rate from {source_fps:g} to {target_fps:g} fps")
    step = source_fps / target_fps
    count = int(np.floor((num_frames - 1) / step + 1e-9)) + 1 if num_frames else 0
    return np.floor(np.arange(count) * step + 1e-9).astype(np.int64)
