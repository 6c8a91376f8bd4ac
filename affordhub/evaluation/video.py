"""Rollout videos (H.264 mp4 through PyAV) and PNG contact sheets of evaluation episodes.

Each frame shows, side by side: the policy's overhead observation | the goal image | the pitched side
camera, the two 64x64 images upscaled (nearest neighbour, so pixels stay pixels) to the side camera's height,
under a header line with the step and the success state.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

HEADER_PX = 18
PANEL_GAP_PX = 2
MIN_PANEL_PX = 192  # 64x64 observations are upscaled to at least this height to be viewable


def _upscale(image: np.ndarray, height: int) -> np.ndarray:
    """Resize an (h, w, 3) image to `height` rows keeping its aspect, nearest neighbour."""
    h, w = image.shape[:2]
    if h == height:
        return image
    return cv2.resize(image, (max(1, round(w * height / h)), height), interpolation=cv2.INTER_NEAREST)


def compose_frame(observation: np.ndarray, goal: np.ndarray, side: np.ndarray | None, caption: str) -> np.ndarray:
    """One video frame: observation | goal | side camera with a caption header; even width and height (yuv420p)."""
    height = max(MIN_PANEL_PX, side.shape[0] if side is not None else 0)
    panels = [_upscale(observation, height), _upscale(goal, height)]
    if side is not None:
        panels.append(_upscale(side, height))
    gap = np.full((height, PANEL_GAP_PX, 3), 255, np.uint8)
    body = panels[0]
    for panel in panels[1:]:
        body = np.concatenate([body, gap, panel], axis=1)
    header = np.zeros((HEADER_PX, body.shape[1], 3), np.uint8)
    labels = ["observation", "goal"] + (["side camera"] if side is not None else [])
    x = 4
    for label, panel in zip(labels, panels, strict=True):
        cv2.putText(header, label, (x, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (200, 200, 200), 1, cv2.LINE_AA)
        x += panel.shape[1] + PANEL_GAP_PX
    frame = np.concatenate([header, body], axis=0)
    cv2.putText(frame, caption, (4, frame.shape[0] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 0), 1, cv2.LINE_AA)
    h, w = frame.shape[:2]
    return np.ascontiguousarray(frame[: h - h % 2, : w - w % 2])


class Mp4Writer:
    """Streams RGB uint8 frames of one size into an H.264 (yuv420p) mp4.

    Frames are encoded as they come (a 150-step episode at 800 px wide would be ~90 MB held in memory).
    The file is written under a temporary name and renamed by `close()`; `abort()` removes it.
    """

    def __init__(self, path: Path, fps: int):
        import av

        self.path = path
        self._av = av
        path.parent.mkdir(parents=True, exist_ok=True)
        self._partial = path.with_name(path.stem + ".partial.mp4")
        self._container = av.open(str(self._partial), mode="w")
        self._stream = None
        self._fps = fps

    def add(self, frame: np.ndarray) -> None:
        """Encode one (H, W, 3) uint8 frame; the first frame fixes the size."""
        if self._stream is None:
            self._stream = self._container.add_stream("libx264", rate=self._fps)
            self._stream.height, self._stream.width = frame.shape[:2]
            self._stream.pix_fmt = "yuv420p"
            self._stream.options = {"crf": "18", "preset": "veryfast"}
        self._container.mux(self._stream.encode(self._av.VideoFrame.from_ndarray(frame, format="rgb24")))

    def close(self) -> Path:
        """Flush the encoder and move the finished file into place."""
        if self._stream is None:
            self.abort()
            raise ValueError(f"{self.path}: no frames to write")
        self._container.mux(self._stream.encode())
        self._container.close()
        self._partial.replace(self.path)
        return self.path

    def abort(self) -> None:
        """Drop a video that will not be finished."""
        self._container.close()
        self._partial.unlink(missing_ok=True)


def write_contact_sheet(
    observations: list[np.ndarray], goal: np.ndarray, path: Path, columns: int = 6, scale: int = 3
) -> Path:
    """A one-row PNG: `columns` evenly spaced observations of the episode, then the goal image."""
    if not observations:
        raise ValueError(f"{path}: no observations for the contact sheet")
    picks = np.unique(np.linspace(0, len(observations) - 1, num=min(columns, len(observations))).round().astype(int))
    tiles = [observations[i] for i in picks] + [goal]
    size = observations[0].shape[0] * scale
    pieces = []
    for i, tile in enumerate(tiles):
        if i:  # a wider gap sets the goal apart from the trajectory
            width = PANEL_GAP_PX * (6 if i == len(tiles) - 1 else 2)
            pieces.append(np.full((size, width, 3), 255, np.uint8))
        pieces.append(_upscale(tile, size))
    sheet = np.concatenate(pieces, axis=1)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR)):
        raise OSError(f"{path}: could not write the PNG")
    return path
