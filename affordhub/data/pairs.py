"""`FramePairDataset`: (o_c, o_g) pairs from the same episode of one or more LeRobot datasets.

The paper trains on "pairwise frames extracted from" SSv2, Berkeley and CoStar without saying how
the pairs were cut; `PairGap` makes that choice explicit:
- `PairGap.seconds(min_s, max_s)`: o_g is a later frame of the same episode, `min_s..max_s` seconds
  after o_c (uniformly drawn each time an item is read); `max_s=None` reaches the episode's end.
- `PairGap.last()`: o_g is the last frame of the episode (the hindsight relabelling the paper uses
  for behaviour cloning, o_g = o_T).
- `PairGap.start(max_s)`: o_c is one of the episode's first `max_s` seconds (the scene before the
  interaction), o_g its last frame (the scene after it).
- `PairGap.first_last()`: one pair per episode, (first frame, last frame): `start(0)`.
`PairGap.paper_default()` is `seconds(1.0, None)`: a goal at least one second ahead, so the pair
shows the result of an interaction, anywhere up to the end of the clip.

Sources are local folders or Hub repo ids (read from the local cache when it holds them). Frames are read
through lerobot: the metadata with `LeRobotDataset`, video frames with lerobot's
PyAV decoder (`decode_video_frames`), PNG frames from its HF dataset. When all frames fit in
`cache_bytes` (default 2 GiB: about 170k frames at 64 px), whole episodes are decoded once and kept
in memory, so a pair costs one decode of its episode the first time and nothing afterwards;
larger datasets decode only the two frames of each pair.
"""

from __future__ import annotations

import itertools
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from affordhub.data.relabel import PairGap, hindsight_goal_frames
from affordhub.data.sources import is_hub_repo_id, resolve_dataset_root
from affordhub.keys import OBS_GOAL_IMAGE, OBS_IMAGE
from affordhub.utils.images import center_crop_resize_tensor


@dataclass
class _Source:
    """One opened dataset: its lerobot handle and per-episode bookkeeping."""

    root: Path
    dataset: object  # LeRobotDataset
    fps: int
    size: tuple[int, int]
    episode_from: np.ndarray  # dataset index of each episode's first frame
    episode_length: np.ndarray
    episode_task: list[str]
    is_video: bool
    camera_key: str


CHANNEL_ORDERS = list(itertools.permutations(range(3)))  # RGB channel orders of `channel_shuffle`; 0 is RGB


class FramePairDataset(torch.utils.data.Dataset):
    """(current, goal) pairs over one or more LeRobot datasets: local folders or Hub repo ids.

    `roots` mixes folders (converted here) and Hub repo ids of LeRobot datasets (e.g. the Open-X ports under
    `lerobot/`), found in the local cache first (`affordhub.data.sources.resolve_dataset_root`; `revision` picks
    the Hub revision, default "v3.0"). Frames come from the camera `camera_key` (`observation.image` in
    affordhub's own datasets) and are centre-cropped and resized to `image_size` as the builders do.

    Item i -> {"observation.image": float32 (3, H, W) in [0, 1] (o_c), "observation.goal_image": same (o_g),
    "episode_index", "dataset_index", "frame_index", "goal_frame_index": int, "hflip": bool, "task": str}.
    Items are the current frames that have a valid goal under `gap`; episodes too short for it are
    left out (`num_excluded_episodes`). `split` holds out whole episodes: `holdout_fraction` of each
    dataset's episodes, chosen by a permutation seeded with (`seed`, dataset index).
    `hflip` mirrors both frames of a pair left-right with probability 1/2 (torch's RNG), an augmentation
    that doubles the scenes a small dataset shows; the item's "hflip" entry says whether it was applied.
    `channel_shuffle` puts both frames' RGB channels in one of the 6 orders, uniformly (torch's RNG), so every
    object is also seen in other colours; the item's "channel_order" entry is the index of the order in
    `CHANNEL_ORDERS` (0: unchanged).
    """

    def __init__(
        self,
        roots: Sequence[str | Path],
        *,
        gap: PairGap | None = None,
        weights: Sequence[float] | None = None,
        split: Literal["train", "holdout", "all"] = "all",
        holdout_fraction: float = 0.1,
        seed: int = 0,
        image_size: int | None = None,
        cache_bytes: int = 2 << 30,
        hflip: bool = False,
        channel_shuffle: bool = False,
        camera_key: str = OBS_IMAGE,
        revision: str | None = None,
    ):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        if isinstance(roots, str | Path):
            roots = [roots]
        if not roots:
            raise ValueError("FramePairDataset needs at least one dataset root")
        if split not in ("train", "holdout", "all"):
            raise ValueError(f"split must be 'train', 'holdout' or 'all', got {split!r}")
        if not 0.0 <= holdout_fraction < 1.0:
            raise ValueError(f"holdout_fraction must be in [0, 1), got {holdout_fraction}")
        if weights is not None and (len(weights) != len(roots) or any(w < 0 for w in weights) or sum(weights) <= 0):
            raise ValueError(
                f"weights must be {len(roots)} non-negative numbers with a positive sum, got {list(weights)}"
            )
        self.gap = gap or PairGap.paper_default()
        self.split = split
        self.weights = list(weights) if weights is not None else None
        self.seed = seed
        self.hflip = hflip
        self.channel_shuffle = channel_shuffle
        self.sources: list[_Source] = []
        for source in roots:
            root = resolve_dataset_root(source, revision)
            repo_id = str(source) if is_hub_repo_id(source) else f"local/{root.name}"
            dataset = LeRobotDataset(repo_id, root=root, video_backend="pyav")
            feature = dataset.meta.features.get(camera_key)
            if feature is None or feature["dtype"] not in ("image", "video"):
                cameras = ", ".join(dataset.meta.camera_keys) or "none"
                raise ValueError(
                    f"{source} has no camera {camera_key!r} (its cameras: {cameras}); choose one as camera_key"
                )
            episodes = dataset.meta.episodes
            self.sources.append(
                _Source(
                    root=root,
                    dataset=dataset,
                    fps=dataset.meta.fps,
                    size=tuple(feature["shape"][:2]),
                    episode_from=np.asarray(episodes["dataset_from_index"], np.int64),
                    episode_length=np.asarray(episodes["length"], np.int64),
                    episode_task=[tasks[0] for tasks in episodes["tasks"]],
                    is_video=feature["dtype"] == "video",
                    camera_key=camera_key,
                )
            )
        sizes = {source.size for source in self.sources}
        if image_size is None and (len(sizes) > 1 or any(h != w for h, w in sizes)):
            raise ValueError(
                f"the datasets have image sizes {sorted(sizes)}: pass image_size (frames are centre-cropped "
                "and resized to it)"
            )
        self.image_size = image_size
        self._build_index(holdout_fraction)
        self._cache: OrderedDict[tuple[int, int], torch.Tensor] = OrderedDict()
        self._cache_bytes, self._cached_bytes = cache_bytes, 0
        # Whole-episode caching pays off only when the frames fit: otherwise decode just the two frames.
        total_bytes = sum(int(s.episode_length.sum()) * s.size[0] * s.size[1] * 3 for s in self.sources)
        self._cache_episodes = total_bytes <= cache_bytes

    # -- index ----------------------------------------------------------------------------------
    def holdout_episodes(self, dataset_index: int, holdout_fraction: float) -> set[int]:
        """The held-out episode indices of one dataset (deterministic in `seed`)."""
        count = len(self.sources[dataset_index].episode_length)
        if holdout_fraction <= 0 or count < 2:
            return set()
        permutation = np.random.default_rng([self.seed, dataset_index]).permutation(count)
        return set(permutation[: max(1, round(holdout_fraction * count))].tolist())

    def _build_index(self, holdout_fraction: float) -> None:
        datasets, episodes, frames = [], [], []
        self.num_excluded_episodes = 0
        self.episodes_per_dataset = []
        for d, source in enumerate(self.sources):
            held_out = self.holdout_episodes(d, holdout_fraction)
            kept = 0
            for e, length in enumerate(source.episode_length.tolist()):
                if (self.split == "train" and e in held_out) or (self.split == "holdout" and e not in held_out):
                    continue
                anchors = self.gap.current_frames(length, source.fps)
                if not anchors:
                    self.num_excluded_episodes += 1
                    continue
                datasets.extend([d] * len(anchors))
                episodes.extend([e] * len(anchors))
                frames.extend(anchors)
                kept += 1
            self.episodes_per_dataset.append(kept)
        self._item_dataset = np.asarray(datasets, np.int32)
        self._item_episode = np.asarray(episodes, np.int64)
        self._item_frame = np.asarray(frames, np.int64)

    def __len__(self) -> int:
        return len(self._item_frame)

    # -- sampling -------------------------------------------------------------------------------
    def make_sampler(self, num_samples: int, generator: torch.Generator | None = None) -> torch.utils.data.Sampler:
        """A sampler drawing `num_samples` items with replacement; dataset d is drawn with probability
        weights[d] / sum(weights) (uniform over items when `weights` is None)."""
        if len(self) == 0:
            raise ValueError("the dataset has no pairs to sample")
        if self.weights is None:
            return torch.utils.data.RandomSampler(self, replacement=True, num_samples=num_samples, generator=generator)
        counts = np.bincount(self._item_dataset, minlength=len(self.sources)).astype(np.float64)
        per_dataset = np.array(self.weights, np.float64)
        per_dataset[counts == 0] = 0.0
        if per_dataset.sum() <= 0:
            raise ValueError("every dataset with a positive weight is empty")
        item_weights = (per_dataset / np.maximum(counts, 1))[self._item_dataset]
        return torch.utils.data.WeightedRandomSampler(
            torch.as_tensor(item_weights), num_samples, replacement=True, generator=generator
        )

    # -- reading --------------------------------------------------------------------------------
    def __getitem__(self, index: int) -> dict:
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} pairs")
        d, e, t = int(self._item_dataset[index]), int(self._item_episode[index]), int(self._item_frame[index])
        source = self.sources[d]
        length = int(source.episode_length[e])
        goal = int(hindsight_goal_frames(t, length, self.gap, source.fps))
        if self._cache_episodes:
            frames = self._episode_frames(d, e)
            current, target = frames[t], frames[goal]
        else:
            current, target = self._decode_frames(source, e, [t, goal])
        current_image, goal_image = self._to_float(current), self._to_float(target)
        flipped = self.hflip and bool(torch.rand(()) < 0.5)
        if flipped:
            current_image, goal_image = current_image.flip(-1), goal_image.flip(-1)
        channel_order = int(torch.randint(len(CHANNEL_ORDERS), ())) if self.channel_shuffle else 0
        if channel_order:
            order = list(CHANNEL_ORDERS[channel_order])
            current_image, goal_image = current_image[order], goal_image[order]
        return {
            OBS_IMAGE: current_image,
            OBS_GOAL_IMAGE: goal_image,
            "episode_index": e,
            "dataset_index": d,
            "frame_index": t,
            "goal_frame_index": goal,
            "hflip": flipped,
            "channel_order": channel_order,
            "task": source.episode_task[e],
        }

    def _to_float(self, frame: torch.Tensor) -> torch.Tensor:
        """A uint8 (3, H, W) frame -> float in [0, 1], centre-cropped and resized to `image_size` if set."""
        if self.image_size is None:
            return frame.to(torch.float32) / 255.0
        return center_crop_resize_tensor(frame, self.image_size)

    def _episode_frames(self, d: int, e: int) -> torch.Tensor:
        """All frames of episode e of dataset d as uint8 (T, 3, H, W), from the LRU cache or decoded once."""
        key = (d, e)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        source = self.sources[d]
        frames = self._decode_frames(source, e, list(range(int(source.episode_length[e]))))
        self._cache[key] = frames
        self._cached_bytes += frames.numel()
        while self._cached_bytes > self._cache_bytes and len(self._cache) > 1:
            _, evicted = self._cache.popitem(last=False)
            self._cached_bytes -= evicted.numel()
        return frames

    @staticmethod
    def _decode_frames(source: _Source, e: int, frame_indices: list[int]) -> torch.Tensor:
        """Frames `frame_indices` of episode e as uint8 (N, 3, H, W), read through lerobot."""
        dataset = source.dataset
        if source.is_video:
            from lerobot.datasets.video_utils import decode_video_frames

            offset = dataset.meta.episodes[e][f"videos/{source.camera_key}/from_timestamp"]
            path = dataset.root / dataset.meta.get_video_file_path(e, source.camera_key)
            timestamps = [offset + i / source.fps for i in frame_indices]
            return decode_video_frames(path, timestamps, dataset.tolerance_s, "pyav", return_uint8=True)
        start = int(source.episode_from[e])
        rows = dataset.hf_dataset[[start + i for i in frame_indices]][source.camera_key]
        return (torch.stack(list(rows)) * 255.0).round_().to(torch.uint8)
