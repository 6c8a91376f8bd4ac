"""Image operations shared by every source: the paper's square RGB frames."""

from __future__ import annotations

import numpy as np

from affordhub.data.frames import center_crop_resize  # noqa: F401  (the builders' crop, shared with training)


def subsample_indices(num_frames: int, source_fps: float, target_fps: float) -> np.ndarray:
    """Indices of the frames kept when a `source_fps` clip is resampled to `target_fps` (<= source_fps)."""
    if target_fps > source_fps + 1e-6:
        raise ValueError(f"cannot raise the frame rate from {source_fps:g} to {target_fps:g} fps")
    step = source_fps / target_fps
    count = int(np.floor((num_frames - 1) / step + 1e-9)) + 1 if num_frames else 0
    return np.floor(np.arange(count) * step + 1e-9).astype(np.int64)
