"""FramePairDataset: pairs from one episode, gap policies, episode-level split, mixing weights, resizing."""

from dataclasses import dataclass

import numpy as np
import pytest
import torch

from affordhub.data import FramePairDataset, PairGap
from affordhub.data.pairs import CHANNEL_ORDERS
from dataset_builders.base import Episode, Source
from dataset_builders.samples import draw_scene
from dataset_builders.writer import ConvertOptions, convert


@dataclass(frozen=True)
class ClipOptions:
    lengths: tuple[int, ...] = (12, 25, 8, 30, 15, 20, 4)


class ClipSource(Source):
    """Episodes whose every frame is stamped with (episode, frame) in its pixel values, to check pairing exactly."""

    name = "clips"
    license = "mit"
    fps = 10

    options_class = ClipOptions

    def list_items(self):
        return [str(i) for i in range(len(self.options.lengths))]

    def read_item(self, item):
        episode, length = int(item), self.options.lengths[int(item)]
        frames = np.zeros((length, 32, 32, 3), np.uint8)
        frames[..., 0] = 10 * episode
        frames[..., 1] = 5 * np.arange(length)[:, None, None]
        yield Episode(f"clip{episode}", frames, 10.0, f"task {episode}", metadata={"clip": episode})


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    """Two lossless datasets (different lengths, sizes 32 and 16) and one video dataset of sample scenes."""
    root = tmp_path_factory.mktemp("pairs")
    convert(
        ClipSource("x", ClipOptions((12, 25, 8, 30, 15, 20, 4))),
        root / "a",
        ConvertOptions(progress=False, size=32, image_format="png"),
    )
    convert(
        ClipSource("x", ClipOptions((9, 40))), root / "b", ConvertOptions(progress=False, size=16, image_format="png")
    )

    class SceneSource(ClipSource):
        def read_item(self, item):
            frames = np.stack([draw_scene(48, 64, t, 10, seed=int(item)) for t in range(10)])
            yield Episode(f"scene{item}", frames, 10.0, "push the red block", metadata={})

    convert(SceneSource("x", ClipOptions((1, 1))), root / "video", ConvertOptions(progress=False, size=32))
    return root


def stamp(image: torch.Tensor) -> tuple[int, int]:
    """(episode, frame) read back from a ClipSource frame."""
    red, green = (image[:2, 8, 8] * 255).round().int().tolist()
    return red // 10, green // 5


def test_seconds_gap_pairs_come_from_one_episode_within_bounds(clips):
    torch.manual_seed(0)
    dataset = FramePairDataset([clips / "a"], gap=PairGap.seconds(0.5, 1.0))
    lengths = [12, 25, 8, 30, 15, 20, 4]
    assert len(dataset) == sum(n - 5 for n in lengths if n > 5)
    assert dataset.num_excluded_episodes == 1  # the 4-frame clip has no frame 0.5 s ahead
    offsets = set()
    for index in range(0, len(dataset), 3):
        item = dataset[index]
        assert item["observation.image"].dtype == torch.float32 and item["observation.image"].shape == (3, 32, 32)
        assert 0.0 <= item["observation.goal_image"].min() and item["observation.goal_image"].max() <= 1.0
        (e_c, t_c), (e_g, t_g) = stamp(item["observation.image"]), stamp(item["observation.goal_image"])
        assert e_c == e_g == item["episode_index"] and t_c == item["frame_index"] and t_g == item["goal_frame_index"]
        assert 5 <= t_g - t_c <= 10 and t_g < lengths[e_c]
        assert item["task"] == f"task {e_c}" and item["dataset_index"] == 0
        offsets.add(t_g - t_c)
    assert len(offsets) > 3  # the offset is drawn, not fixed


def test_last_and_first_last_modes(clips):
    last = FramePairDataset([clips / "a"], gap=PairGap.last())
    assert len(last) == sum(n - 1 for n in [12, 25, 8, 30, 15, 20, 4])
    for index in (0, 11, len(last) - 1):
        item = last[index]
        assert item["goal_frame_index"] == [12, 25, 8, 30, 15, 20, 4][item["episode_index"]] - 1
        assert stamp(item["observation.goal_image"])[1] == item["goal_frame_index"]
    first_last = FramePairDataset([clips / "a"], gap=PairGap.first_last())
    assert len(first_last) == 7
    assert [(first_last[i]["frame_index"], first_last[i]["goal_frame_index"]) for i in (0, 3)] == [(0, 11), (0, 29)]


def test_start_mode_pairs_the_first_seconds_with_the_last_frame(clips):
    lengths = [12, 25, 8, 30, 15, 20, 4]
    fps = FramePairDataset([clips / "a"]).sources[0].fps
    window = 5  # frames 0..4 of each episode, never the last frame itself
    start = FramePairDataset([clips / "a"], gap=PairGap.start((window - 1) / fps))
    assert len(start) == sum(min(window, n - 1) for n in lengths)
    pairs = {
        (start[i]["episode_index"], start[i]["frame_index"], start[i]["goal_frame_index"]) for i in range(len(start))
    }
    assert pairs == {(e, t, n - 1) for e, n in enumerate(lengths) for t in range(min(window, n - 1))}
    with pytest.raises(ValueError, match="max_seconds >= 0"):
        PairGap("start", 0.0, -1.0)


def test_split_is_by_episode_and_deterministic(clips):
    gap = PairGap.last()
    train = FramePairDataset([clips / "a"], gap=gap, split="train", holdout_fraction=0.3, seed=1)
    holdout = FramePairDataset([clips / "a"], gap=gap, split="holdout", holdout_fraction=0.3, seed=1)
    everything = FramePairDataset([clips / "a"], gap=gap, split="all")
    train_episodes = {train[i]["episode_index"] for i in range(len(train))}
    holdout_episodes = {holdout[i]["episode_index"] for i in range(len(holdout))}
    assert len(holdout_episodes) == 2 and not train_episodes & holdout_episodes
    assert train_episodes | holdout_episodes == set(range(7)) and len(train) + len(holdout) == len(everything)
    again = FramePairDataset([clips / "a"], gap=gap, split="holdout", holdout_fraction=0.3, seed=1)
    assert {again[i]["episode_index"] for i in range(len(again))} == holdout_episodes
    other = [
        FramePairDataset([clips / "a"], gap=gap, split="holdout", holdout_fraction=0.3, seed=s).holdout_episodes(0, 0.3)
        for s in range(2, 8)
    ]
    assert any(episodes != holdout_episodes for episodes in other)


def test_mixing_weights_and_image_size(clips):
    with pytest.raises(ValueError, match="image_size"):
        FramePairDataset([clips / "a", clips / "b"])
    dataset = FramePairDataset([clips / "a", clips / "b"], gap=PairGap.last(), weights=[1.0, 3.0], image_size=24)
    sizes = [dataset[i]["observation.image"].shape for i in (0, len(dataset) - 1)]
    assert sizes == [(3, 24, 24), (3, 24, 24)]
    sampler = dataset.make_sampler(4000, generator=torch.Generator().manual_seed(0))
    drawn = np.array([int(dataset._item_dataset[i]) for i in sampler])
    assert len(drawn) == 4000 and abs((drawn == 1).mean() - 0.75) < 0.04  # b has far fewer pairs but weight 3
    uniform = FramePairDataset([clips / "a", clips / "b"], gap=PairGap.last(), image_size=24)
    drawn = np.array(
        [int(uniform._item_dataset[i]) for i in uniform.make_sampler(4000, generator=torch.Generator().manual_seed(0))]
    )
    assert abs((drawn == 1).mean() - 47 / (47 + 113)) < 0.04  # without weights: uniform over pairs
    with pytest.raises(ValueError, match="weights"):
        FramePairDataset([clips / "a"], weights=[1.0, 2.0])


def test_video_dataset_through_a_dataloader(clips):
    dataset = FramePairDataset([clips / "video"], gap=PairGap.first_last())
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=2, sampler=dataset.make_sampler(4, torch.Generator().manual_seed(0))
    )
    batch = next(iter(loader))
    assert batch["observation.image"].shape == (2, 3, 32, 32) and batch["task"] == ["push the red block"] * 2
    current = (batch["observation.image"][0].permute(1, 2, 0).numpy() * 255).round()
    goal = (batch["observation.goal_image"][0].permute(1, 2, 0).numpy() * 255).round()
    middle = slice(14, 18)
    assert (
        current[middle, 4:8].mean(axis=(0, 1))[0] > 150 and goal[middle, 24:28].mean(axis=(0, 1))[0] > 150
    )  # red moved left -> right
    assert current[middle, 24:28].mean(axis=(0, 1))[0] < 120


def test_bad_arguments(clips, tmp_path):
    with pytest.raises(FileNotFoundError, match="not a LeRobot dataset"):
        FramePairDataset([tmp_path])
    with pytest.raises(ValueError, match="split"):
        FramePairDataset([clips / "a"], split="test")
    with pytest.raises(ValueError, match="max_seconds"):
        PairGap.seconds(2.0, 1.0)


@pytest.mark.parametrize("name", ["a", "video"])
def test_two_frame_decoding_matches_the_episode_cache(clips, name):
    cached = FramePairDataset([clips / name], gap=PairGap.last())
    direct = FramePairDataset([clips / name], gap=PairGap.last(), cache_bytes=0)  # too small: decode pairs only
    assert cached._cache_episodes and not direct._cache_episodes
    for index in (0, len(cached) // 2, len(cached) - 1):
        for key in ("observation.image", "observation.goal_image"):
            torch.testing.assert_close(cached[index][key], direct[index][key], atol=0, rtol=0)


def test_hflip_mirrors_both_frames_of_a_pair_together(clips):
    plain = FramePairDataset([clips / "video"], gap=PairGap.last())
    flipping = FramePairDataset([clips / "video"], gap=PairGap.last(), hflip=True)
    flags = []
    for index in range(len(plain)):
        torch.manual_seed(index)
        expected = plain[index]
        torch.manual_seed(index)
        item = flipping[index]
        flags.append(item["hflip"])
        assert not expected["hflip"]
        for key in ("observation.image", "observation.goal_image"):
            want = expected[key].flip(-1) if item["hflip"] else expected[key]
            torch.testing.assert_close(item[key], want)
    assert any(flags) and not all(flags)  # about half of the pairs are mirrored (18 pairs here)


def test_channel_shuffle_puts_both_frames_in_one_channel_order(clips):
    plain = FramePairDataset([clips / "video"], gap=PairGap.last())
    shuffling = FramePairDataset([clips / "video"], gap=PairGap.last(), channel_shuffle=True)
    orders = set()
    for index in range(len(plain)):
        expected = plain[index]
        item = shuffling[index]
        orders.add(item["channel_order"])
        assert expected["channel_order"] == 0
        order = list(CHANNEL_ORDERS[item["channel_order"]])
        for key in ("observation.image", "observation.goal_image"):
            torch.testing.assert_close(item[key], expected[key][order], atol=0, rtol=0)
    assert len(orders) >= 3 and CHANNEL_ORDERS[0] == (0, 1, 2)  # 18 pairs draw several of the 6 orders
