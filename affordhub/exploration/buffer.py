"""Exploration episodes on disk and the replay buffer that holds them.

One episode is one `.npz` file (`episodes/episode_NNNNNN.npz`, written to a temporary name and renamed, so a
killed run never leaves half a file; read back with `allow_pickle=False`):

    frames          uint8 (T+1, S, S, 3)  o_1 .. o_T, then the final frame after the arm's retreat
    codes           int16 (T+1, h, w)     VQ code indices of the frames (the policy's input)
    states          float32 (T+1, 4)      end-effector x, y, z and gripper opening
    actions         float32 (T, 4)        the executed (noisy, clipped) position-mode actions
    goal_image      uint8 (S, S, 3)       the goal the explorer pursued (o_1 for explorers without goals)
    goal_codes      int16 (h, w)
    object_positions float32 (T+2, n, 3)  object centres at reset, after each action, after the retreat
    metadata        JSON string           provenance: method, sampler source, seed, objects, oracle goal, ...
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ARRAYS = ("frames", "codes", "states", "actions", "goal_image", "goal_codes", "object_positions")


@dataclass
class EpisodeRecord:
    """One exploration episode (see the module docstring for the arrays)."""

    index: int
    frames: np.ndarray
    codes: np.ndarray
    states: np.ndarray
    actions: np.ndarray
    goal_image: np.ndarray
    goal_codes: np.ndarray
    object_positions: np.ndarray
    metadata: dict = field(default_factory=dict)

    @property
    def num_actions(self) -> int:
        """T, the number of policy actions (frames hold one more: the retreated final frame)."""
        return len(self.actions)

    def save(self, path: Path) -> None:
        """Write the episode atomically to `path` (.npz)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        arrays = {name: getattr(self, name) for name in ARRAYS}
        np.savez(tmp, **arrays, metadata=np.array(json.dumps({"index": self.index, **self.metadata})))
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path) -> EpisodeRecord:
        """Read an episode written by `save` (no pickle); ValueError naming the file if it is unreadable."""
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in ARRAYS}
                metadata = json.loads(str(data["metadata"]))
        except (OSError, KeyError, ValueError) as error:
            raise ValueError(f"{path}: not a readable exploration episode ({error})") from None
        index = int(metadata.pop("index"))
        return cls(index=index, metadata=metadata, **arrays)


def episode_path(run_dir: Path, index: int) -> Path:
    """Where episode `index` of a run is stored."""
    return Path(run_dir) / "episodes" / f"episode_{index:06d}.npz"


class ReplayBuffer:
    """The episodes explored so far, in episode order, with their code grids stacked for fast sampling."""

    def __init__(self):
        self.episodes: list[EpisodeRecord] = []

    def __len__(self) -> int:
        return len(self.episodes)

    def add(self, episode: EpisodeRecord) -> None:
        """Append an episode (episodes must arrive in index order)."""
        if episode.index != len(self.episodes):
            raise ValueError(f"episode {episode.index} added to a buffer holding {len(self.episodes)} episodes")
        self.episodes.append(episode)

    @property
    def num_transitions(self) -> int:
        """Total (o_t, a_t) pairs in the buffer."""
        return sum(ep.num_actions for ep in self.episodes)
