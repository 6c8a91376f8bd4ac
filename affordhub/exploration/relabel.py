"""Hindsight relabelling: (o_t, a_t) tuples from the replay buffer with a goal from the same trajectory.

- `final` (the paper's): o_g = o_T, the episode's last frame (after the arm's retreat);
- `future` (GCSL / HER-future): o_g = a frame drawn uniformly from o_{t+1} .. o_T of the same episode.

With action chunking the target of (o_t, o_g) is the chunk a_t .. a_{t+k-1} of the same trajectory
(`action_chunk_indices`), the last action repeated past the episode's end.

Tuples are drawn uniformly over all transitions of the buffer with a seeded `torch.Generator`, so a batch
depends only on the buffer and the generator state. The goal frame itself comes from the project's one
relabelling rule, `affordhub.data.relabel.hindsight_goal_frames` (also used by `FramePairDataset` and the
`lerobot-train` action stage).
"""

from __future__ import annotations

import torch

from affordhub.data.relabel import PairGap, hindsight_goal_frames

RELABEL_STRATEGIES = ("final", "future")
# "future": any later frame, i.e. at least one frame (0 s at 1 frame per step, clipped to one frame) ahead.
GAPS = {"final": PairGap.last(), "future": PairGap.seconds(0.0, None)}


def sample_relabelled(
    lengths: torch.Tensor, batch_size: int, strategy: str, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Indices of a relabelled batch: (episode, t, goal_t) each (batch_size,) int64.

    `lengths[e]` is the number of actions T_e of episode e (its frames are 0 .. T_e, frame T_e the final one);
    t is in [0, T_e) and goal_t in (t, T_e] (`final`: always T_e).
    """
    if strategy not in RELABEL_STRATEGIES:
        raise ValueError(f"unknown relabelling {strategy!r}; choose one of {', '.join(RELABEL_STRATEGIES)}")
    lengths = torch.as_tensor(lengths, dtype=torch.int64)
    if lengths.numel() == 0 or int(lengths.min()) < 1:
        raise ValueError("relabelling needs at least one episode, each with at least one action")
    offsets = torch.cumsum(lengths, 0)
    flat = torch.randint(int(offsets[-1]), (batch_size,), generator=generator)
    episode = torch.searchsorted(offsets, flat, right=True)
    t = flat - (offsets[episode] - lengths[episode])
    goal_t = hindsight_goal_frames(t, lengths[episode] + 1, GAPS[strategy], fps=1.0, generator=generator)
    return episode, t, goal_t


def action_chunk_indices(t: torch.Tensor, lengths: torch.Tensor, chunk: int) -> torch.Tensor:
    """Indices (B, chunk) of the actions a_t .. a_{t+chunk-1} within each row's episode, in order; past the
    episode's last action (index `lengths - 1`) the last one is repeated. `t` and `lengths` are (B,) int64."""
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    ahead = t[:, None] + torch.arange(chunk, device=t.device)
    return torch.minimum(ahead, (lengths - 1)[:, None])
