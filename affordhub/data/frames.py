"""Frames to the model's square input: one centre crop and resize for the builders, training and inference."""

from __future__ import annotations

import numpy as np
import torch


def center_crop_resize(frame: np.ndarray, size: int) -> np.ndarray:
    """Centre-crop an (H, W, 3) frame (uint8, or float32 in [0, 1]) to a square and resize it to (size, size, 3).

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


def center_crop_resize_tensor(images: torch.Tensor, size: int) -> torch.Tensor:
    """`center_crop_resize` for tensors (..., 3, H, W): float in [0, 1] out, on the input's device.

    uint8 frames are resized as uint8 (the very bytes the builders write), then scaled to [0, 1]; float frames
    are resized in float. Images already at `size` x `size` are only converted.
    """
    if images.ndim < 3 or images.shape[-3] != 3:
        raise ValueError(f"images must be (..., 3, H, W), got shape {tuple(images.shape)}")
    if tuple(images.shape[-2:]) != (size, size):
        frames = images.detach().movedim(-3, -1).reshape(-1, *images.shape[-2:], 3).cpu()
        frames = frames.numpy() if frames.dtype == torch.uint8 else frames.float().numpy()
        resized = np.stack([center_crop_resize(frame, size) for frame in frames])
        images = torch.from_numpy(resized).to(images.device).movedim(-1, -3).reshape(*images.shape[:-3], 3, size, size)
    return images.float() / 255.0 if images.dtype == torch.uint8 else images.float().clamp(0, 1)
