"""Hindsight goal relabelling: which later frame of the same episode becomes the goal of a frame.

One rule, `PairGap`, for every place a goal is cut from an episode: the (current, goal) pairs of
`FramePairDataset`, the `action` stage trained through `lerobot-train`, and behaviour cloning on explored
trajectories (the paper relabels with the last frame, o_g = o_T; "any later frame" is GCSL / HER-future).

- `hindsight_goal_frames(frame_index, episode_length, gap, fps)`: the goal frame of each frame when the whole
  episode is at hand (a replay buffer, a decoded episode).
- With `lerobot-train` the policy sees only the frames lerobot's `delta_timestamps` loaded, so the same rule is
  applied to a fixed set of candidate offsets: `goal_candidate_offsets` are the delta indices to load and
  `pick_goal_candidates` draws the goal among the loaded candidates that lie inside the episode. Lerobot clamps
  an offset past the episode's end to the episode's last frame (and flags it `_is_pad`), which is how the last
  frame is reached (`LAST_FRAME_OFFSET`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch


@dataclass(frozen=True)
class PairGap:
    """How the goal frame o_g is chosen for a current frame o_c (see the module docstring)."""

    mode: Literal["seconds", "last", "start"] = "seconds"
    min_seconds: float = 1.0
    max_seconds: float | None = None

    def __post_init__(self):
        if self.mode not in ("seconds", "last", "start"):
            raise ValueError(f"PairGap mode must be 'seconds', 'last' or 'start', got {self.mode!r}")
        if self.mode == "start" and (self.max_seconds is None or self.max_seconds < 0):
            raise ValueError(f"a 'start' gap needs max_seconds >= 0, got {self.max_seconds}")
        if self.mode == "seconds":
            if self.min_seconds < 0:
                raise ValueError(f"min_seconds must be >= 0, got {self.min_seconds}")
            if self.max_seconds is not None and self.max_seconds < self.min_seconds:
                raise ValueError(f"max_seconds ({self.max_seconds}) is below min_seconds ({self.min_seconds})")

    @classmethod
    def seconds(cls, min_seconds: float, max_seconds: float | None = None) -> PairGap:
        """Goal `min_seconds..max_seconds` after the current frame (None: up to the episode's last frame)."""
        return cls("seconds", min_seconds, max_seconds)

    @classmethod
    def last(cls) -> PairGap:
        """Goal = the episode's last frame, for every earlier frame."""
        return cls("last")

    @classmethod
    def start(cls, max_seconds: float) -> PairGap:
        """Current frames from the episode's first `max_seconds` (the scene before the interaction), goal = its
        last frame (the scene after it)."""
        return cls("start", 0.0, max_seconds)

    @classmethod
    def first_last(cls) -> PairGap:
        """One pair per episode: its first and its last frame (`start(0)`)."""
        return cls.start(0.0)

    @classmethod
    def paper_default(cls) -> PairGap:
        """The default of `FramePairDataset`: `seconds(1.0, None)`."""
        return cls("seconds", 1.0, None)

    def offsets(self, length: int, fps: float) -> tuple[int, int]:
        """(smallest, largest) goal offset in frames for an episode of `length` frames (largest may be < smallest)."""
        if self.mode != "seconds":
            return (1, length - 1)
        low = max(1, math.ceil(self.min_seconds * fps - 1e-6))
        high = length - 1 if self.max_seconds is None else min(length - 1, math.floor(self.max_seconds * fps + 1e-6))
        return low, high

    def current_frames(self, length: int, fps: float) -> range:
        """The frames of an episode of `length` frames that get a goal under this gap (empty if none does)."""
        low, high = self.offsets(length, fps)
        if high < low:
            return range(0)
        if self.mode == "start":
            return range(min(math.floor(self.max_seconds * fps + 1e-6) + 1, length - 1))
        return range(length - low)


# A delta index no episode reaches: lerobot clamps it to the episode's last frame.
LAST_FRAME_OFFSET = 1_000_000


def hindsight_goal_frames(
    frame_index: torch.Tensor | int,
    episode_length: torch.Tensor | int,
    gap: PairGap,
    fps: float,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """The goal frame index of each frame `frame_index` of an episode of `episode_length` frames.

    `gap` "last" / "start": the episode's last frame. "seconds": uniform over the frames
    `gap.min_seconds..gap.max_seconds` after the frame, clipped to the episode (at least one frame ahead).
    A frame with no frame that far ahead gets the episode's last frame. Broadcasts over tensors; draws from
    torch's RNG (or `generator`).
    """
    frame_index = torch.as_tensor(frame_index, dtype=torch.int64)
    last = torch.as_tensor(episode_length, dtype=torch.int64) - 1
    frame_index, last = torch.broadcast_tensors(frame_index, last)
    if gap.mode != "seconds":
        return last.clone()
    low = max(1, math.ceil(gap.min_seconds * fps - 1e-6))
    first = torch.minimum(frame_index + low, last)
    final = (
        last if gap.max_seconds is None else torch.minimum(frame_index + math.floor(gap.max_seconds * fps + 1e-6), last)
    )
    final = torch.maximum(final, first)
    draw = torch.rand(first.shape, generator=generator, device=generator.device if generator else None)
    return first + (draw.to(first.device) * (final - first + 1)).long().clamp_max_(final - first)


def goal_candidate_offsets(gap: PairGap, fps: float, num_candidates: int) -> list[int]:
    """Frame offsets (after the current frame's 0) whose frames lerobot loads as goal candidates.

    "last": the episode's last frame only. "seconds" with `max_seconds`: `num_candidates` offsets evenly spread
    over the allowed gap. "seconds" up to the episode's end: multiples of the smallest gap (1x, 2x, ...); the
    candidates past the episode's end come back as its last frame, which `pick_goal_candidates` also draws.
    """
    if num_candidates < 1:
        raise ValueError(f"num_candidates must be >= 1, got {num_candidates}")
    if gap.mode != "seconds":
        return [LAST_FRAME_OFFSET]
    low = max(1, math.ceil(gap.min_seconds * fps - 1e-6))
    if gap.max_seconds is None:
        return [low * (k + 1) for k in range(num_candidates)]
    high = max(low, math.floor(gap.max_seconds * fps + 1e-6))
    if num_candidates == 1:
        return [low]
    return sorted({round(low + k * (high - low) / (num_candidates - 1)) for k in range(num_candidates)})


def pick_goal_candidates(is_pad: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """Which loaded candidate (B, K) becomes each row's goal: an index (B,) into the K candidates.

    Candidates are in increasing offset order; `is_pad` marks those past the episode's end (lerobot loaded the
    last frame for them). The goal is drawn uniformly among the candidates inside the episode plus, when some
    fell past the end, the episode's last frame (the first padded candidate), so each distinct frame counts once.
    """
    if is_pad.ndim != 2 or is_pad.shape[1] < 1:
        raise ValueError(f"is_pad must be (batch, candidates), got shape {tuple(is_pad.shape)}")
    inside = (~is_pad.bool()).sum(1)
    choices = inside + (inside < is_pad.shape[1]).long()
    draw = torch.rand(choices.shape, generator=generator, device=generator.device if generator else None)
    return (draw.to(choices.device) * choices).long().clamp_max_(choices - 1)
