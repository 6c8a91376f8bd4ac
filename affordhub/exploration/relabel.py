"""Hindsight relabelling: (o_t, a_t) tuples from the replay buffer with a goal from the same trajectory.

- `final` (the paper's): o_g = o_T, the episode's last frame (after the arm's retreat);
- `future` (GCSL / HER-future): o_g = a frame drawn uniformly from o_{t+1} .. o_T of the same episode;
- `next`: o_g = o_{t+1}, the frame the action led to (with primitives: the frame after the primitive).

With action chunking the target of (o_t, o_g) is the chunk a_t .. a_{t+k-1} of the same trajectory
(`action_chunk_indices`), the last action repeated past the episode's end.

Tuples are drawn uniformly over all transitions of the buffer (`bc_tuples="all"`, the paper's) with a seeded
`torch.Generator`, so a batch depends only on the buffer and the generator state. `bc_tuples="contact"` (not the
paper's) draws them uniformly over the contact transitions only: those whose chunk moved an object
(`contact_transitions`, from the simulator's recorded object positions: privileged hindsight that knows which
actions caused the change), plus the approach before each. `bc_tuples="waypoint"` (not the paper's) draws them
only at the starts of the waypoint chunks (`waypoint_chunk_transitions`: the chunks that `--random-waypoint-prob`
replaced, uniform or goal-directed, executed without noise), so BC clones the shared exploration rule's moves and
not the policy's own noisy chunks. The goal frame itself comes from the project's one
relabelling rule, `affordhub.data.relabel.hindsight_goal_frames` (also used by `FramePairDataset` and the
`lerobot-train` action stage).
"""

from __future__ import annotations

import torch

from affordhub.data.relabel import PairGap, hindsight_goal_frames

RELABEL_STRATEGIES = ("final", "future", "next")
# Every transition (the paper's), only those around a contact, or only the starts of the waypoint chunks.
BC_TUPLES = ("all", "contact", "waypoint")
WAYPOINT_CHUNK_SOURCES = ("waypoint", "goal_push", "goal_place")  # `chunk_starts` sources of a waypoint chunk
# The BC-tuple options of every run made before them (`ExploreConfig`'s defaults: the paper's sampling).
BC_TUPLE_DEFAULTS = {"bc_tuples": "all", "contact_threshold": 0.005, "contact_window": 0}
# "future": any later frame, i.e. at least one frame (0 s at 1 frame per step, clipped to one frame) ahead.
GAPS = {"final": PairGap.last(), "future": PairGap.seconds(0.0, None), "next": PairGap.seconds(0.0, 1.0)}


def sample_relabelled(
    lengths: torch.Tensor,
    batch_size: int,
    strategy: str,
    generator: torch.Generator,
    transitions: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Indices of a relabelled batch: (episode, t, goal_t) each (batch_size,) int64.

    `lengths[e]` is the number of actions T_e of episode e (its frames are 0 .. T_e, frame T_e the final one);
    t is in [0, T_e) and goal_t in (t, T_e] (`final`: always T_e). Transitions are drawn uniformly over the whole
    buffer, or with `transitions` (flat indices into the buffer's transitions, episode by episode) uniformly over
    those only.
    """
    if strategy not in RELABEL_STRATEGIES:
        raise ValueError(f"unknown relabelling {strategy!r}; choose one of {', '.join(RELABEL_STRATEGIES)}")
    lengths = torch.as_tensor(lengths, dtype=torch.int64)
    if lengths.numel() == 0 or int(lengths.min()) < 1:
        raise ValueError("relabelling needs at least one episode, each with at least one action")
    offsets = torch.cumsum(lengths, 0)
    if transitions is None:
        flat = torch.randint(int(offsets[-1]), (batch_size,), generator=generator)
    else:
        if transitions.numel() == 0:
            raise ValueError("relabelling was given an empty set of transitions to draw from")
        flat = transitions[torch.randint(transitions.numel(), (batch_size,), generator=generator)]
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


def contact_transitions(object_positions, chunk: int, threshold: float, window: int = 0):
    """Which transitions t of an episode are contact tuples: (T,) bool numpy array.

    `object_positions` (T+2, n, 3) are the object centres at reset, after each of the T actions and after the retreat
    (`buffer.EpisodeRecord`). The chunk a_t .. a_{t+chunk-1} (cut at the episode's end) made contact when some
    object, during it, got more than `threshold` (m) from where it was before a_t; t is a contact tuple when its own
    chunk made contact or one that starts at most `window` transitions later does (the approach before a contact).
    The retreat after the last action is not a policy action and counts for nothing.
    """
    import numpy as np

    positions = np.asarray(object_positions, dtype=np.float64)
    steps = len(positions) - 2
    if steps < 1 or chunk < 1 or window < 0:
        raise ValueError(f"contact_transitions needs T >= 1, chunk >= 1, window >= 0; got {steps}, {chunk}, {window}")
    moved = np.zeros(steps, bool)
    for t in range(steps):
        during = positions[t + 1 : min(t + chunk, steps) + 1]  # after each action of the chunk
        moved[t] = bool((np.linalg.norm(during - positions[t], axis=-1) > threshold).any())
    contact = moved.copy()
    for ahead in range(1, window + 1):
        contact[:-ahead] |= moved[ahead:]
    return contact


def waypoint_chunk_transitions(chunk_starts, steps: int):
    """Which transitions t of an episode of `steps` actions start a waypoint chunk: (T,) bool numpy array.

    `chunk_starts` is the episode's recorded `[t, source]` per planned chunk (`rollout.py`); a chunk whose source is
    "waypoint", "goal_push" or "goal_place" was replaced by the exploration rule and executed without noise.
    ValueError when the list is not such a record (an episode explored before it was recorded has none).
    """
    import numpy as np

    if not isinstance(chunk_starts, list):
        raise ValueError("the episode records no chunk_starts (explored before they were recorded)")
    starts = np.zeros(steps, bool)
    for entry in chunk_starts:
        if not (isinstance(entry, list) and len(entry) == 2 and isinstance(entry[0], int) and 0 <= entry[0] < steps):
            raise ValueError(f"chunk_starts holds {str(entry)[:80]!r}, not [t, source] with 0 <= t < {steps}")
        starts[entry[0]] |= entry[1] in WAYPOINT_CHUNK_SOURCES
    return starts
