"""Image operations shared by every source: bounded decoding of encoded frames, frame-rate resampling.

The square crop every frame gets is `affordhub.utils.images.center_crop_resize`.
"""

from __future__ import annotations

import io

import numpy as np


def decode_image_rgb(data: bytes, max_pixels: int) -> np.ndarray:
    """Decode JPEG or PNG bytes into (H, W, 3) uint8 RGB, refusing what cannot be decoded honestly.

    The size the header declares is checked against `max_pixels` before any pixel is decoded (a few hundred
    bytes can claim 20000 x 20000); a truncated file raises instead of coming out padded with grey; 16-bit
    images are scaled to 8 bits instead of saturating. Raises ValueError with the reason.
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as image:
            if image.format not in ("JPEG", "PNG"):
                raise ValueError(f"not a JPEG or PNG image (found {image.format})")
            check_frame_size(*image.size, max_pixels)
            image.load()  # raises OSError for truncated data
            return image_to_rgb(image)
    except UnidentifiedImageError:
        raise ValueError("not a decodable JPEG or PNG image") from None
    except Image.DecompressionBombError:  # PIL's own header check, far above the default limit, came first
        raise ValueError(
            f"declared frame size is above the limit of {max_pixels} pixels (--max-frame-pixels)"
        ) from None
    except (OSError, SyntaxError) as error:
        raise ValueError(f"corrupt or truncated image ({error})") from error


def check_frame_size(width: int, height: int, max_pixels: int) -> None:
    """Raise ValueError when a declared frame size is empty or above `max_pixels` (checked before decoding)."""
    if width < 1 or height < 1:
        raise ValueError(f"declared frame size {width}x{height} is empty")
    if width * height > max_pixels:
        raise ValueError(
            f"declared frame size {width}x{height} is above the limit of {max_pixels} pixels (--max-frame-pixels)"
        )


def image_to_rgb(image) -> np.ndarray:
    """A loaded PIL image as (H, W, 3) uint8 RGB; 16-bit greyscale (PNG 'I;16', 'I') is scaled, not clipped."""
    if image.mode in ("I;16", "I;16B", "I;16L", "I;16N", "I"):
        values = np.asarray(image, dtype=np.float64)
        peak = 65535.0 if image.mode.startswith("I;16") or values.max(initial=0) > 255 else 255.0
        grey = np.clip(np.rint(values * (255.0 / peak)), 0, 255).astype(np.uint8)
        return np.ascontiguousarray(np.repeat(grey[:, :, None], 3, axis=2))
    return np.asarray(image.convert("RGB"))


def subsample_indices(num_frames: int, source_fps: float, target_fps: float) -> np.ndarray:
    """Indices of the frames kept when a `source_fps` clip is resampled to `target_fps` (<= source_fps)."""
    if target_fps > source_fps + 1e-6:
        raise ValueError(f"cannot raise the frame rate from {source_fps:g} to {target_fps:g} fps")
    step = source_fps / target_fps
    count = int(np.floor((num_frames - 1) / step + 1e-9)) + 1 if num_frames else 0
    return np.floor(np.arange(count) * step + 1e-9).astype(np.int64)
