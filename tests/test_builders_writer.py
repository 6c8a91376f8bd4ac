"""The shared writer: OUT policy, exact resume after crashes and SIGKILL, workers, shards + merge, features."""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from test_builders_helpers import assert_scene_layout, dataset_content, episode_frames, open_dataset

from dataset_builders.base import Episode, Source, SourceError
from dataset_builders.conversion import WORK_DIR, ConversionError, ConvertOptions
from dataset_builders.merge import merge_datasets
from dataset_builders.samples import draw_scene
from dataset_builders.writer import convert

TESTS_DIR = Path(__file__).parent


@dataclass(frozen=True)
class ToyOptions:
    count: int = 7


class ToySource(Source):
    """Synthetic clips with state and action; clip 3 is broken. `delay` slows each item down."""

    name = "toy"
    license = "mit"
    fps = 10
    state_names = ("a", "b")
    action_names = ("u",)
    options_class = ToyOptions

    def __init__(self, src, options=None, delay=0.0):
        super().__init__(src, options)
        self.delay = delay  # deliberately not an option: no effect on content

    def list_items(self):
        return [f"clip{i:02d}" for i in range(self.options.count)]

    def read_item(self, item):
        index = int(item[4:])
        time.sleep(self.delay)
        if index == 3:
            raise SourceError(item, "broken on purpose")
        length = 4 + index % 3
        frames = np.stack([draw_scene(32, 48, t, length, seed=index) for t in range(length)])
        state = np.stack([np.arange(length, dtype=np.float32), np.full(length, index, np.float32)], axis=1)
        yield Episode(
            item, frames, 10.0, f"task {index % 2}", state=state, action=state[:, :1] * 0.5, metadata={"clip": index}
        )


class ImageOnlySource(ToySource):
    """A source without state or action (like SSv2)."""

    name = "imageonly"
    state_names = ()
    action_names = ()


def toy(count=7, delay=0.0, cls=ToySource):
    return cls("toy-src", ToyOptions(count=count), delay=delay)


OPTIONS = dict(progress=False, size=16, image_format="png", items_per_part=3)


def start_toy_conversion(out, options, delay):
    """A conversion of 7 ToySource items into `out` in a child process (to be SIGKILLed by the test)."""
    script = (
        "import sys; from test_builders_writer import ToyOptions, ToySource;"
        "from dataset_builders.writer import ConvertOptions, convert;"
        f"convert(ToySource('toy-src', ToyOptions(count=7), delay={delay}), sys.argv[1], ConvertOptions(**{options!r}))"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS_DIR), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, "-c", script, str(out)], env=env)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "toy"
    report = convert(toy(), out, ConvertOptions(**OPTIONS))
    return out, report, dataset_content(out)


def test_reference_content(reference):
    out, report, content = reference
    assert report.episodes_written == 6 and report.parts == 3 and report.items_total == 7
    assert report.skipped == [{"item": "clip03", "path": "clip03", "reason": "broken on purpose"}]
    assert [p["clip"] for p in content["provenance"]] == [0, 1, 2, 4, 5, 6]
    assert [length for _, length, _ in content["episodes"]] == [4, 5, 6, 5, 6, 4]
    assert content["features"]["observation.state"]["names"] == ["a", "b"]
    first = content["frames"][4]  # episode 1, frame 0
    assert (
        first["episode_index"] == 1
        and first["observation.state"] == [0.0, 1.0]
        and np.ravel(first["action"]).tolist() == [0.0]
    )
    assert not (out / WORK_DIR).exists()
    assert_scene_layout(episode_frames(open_dataset(out), 2))


def test_existing_out_is_refused_then_resume_and_overwrite(reference, tmp_path):
    out = tmp_path / "toy"
    one_part = {**OPTIONS, "items_per_part": 100}
    convert(toy(), out, ConvertOptions(**one_part))
    with pytest.raises(ConversionError, match="already exists.*--resume.*--overwrite"):
        convert(toy(), out, ConvertOptions(**one_part))
    again = convert(toy(), out, ConvertOptions(**one_part, resume=True))  # complete: nothing to do
    assert again.episodes_written == 6
    replaced = convert(toy(count=3), out, ConvertOptions(**one_part, overwrite=True))
    assert replaced.episodes_written == 3 and open_dataset(out).num_episodes == 3
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "file.txt").write_text("x")
    with pytest.raises(ConversionError, match="no conversion to resume"):
        convert(toy(), tmp_path / "other", ConvertOptions(**OPTIONS, resume=True))
    with pytest.raises(ConversionError, match="not a dataset folder"):
        convert(toy(), tmp_path / "other", ConvertOptions(**OPTIONS, overwrite=True))
    assert (tmp_path / "other" / "file.txt").exists()


class _Crash(Exception):
    pass


# os.replace calls of a 3-part run: 1 state.json, 2-7 part.json + part rename (x3), 8 report, 9 assembled, 10-12 publish
@pytest.mark.parametrize("crash_at", [1, 3, 8, 9, 11])
def test_crash_at_each_commit_point_then_resume_is_exact(reference, tmp_path, monkeypatch, crash_at):
    """Every durable step of the writer is an os.replace; dying right before the k-th one and resuming
    must give exactly the reference dataset."""
    real_replace, calls = os.replace, []

    def crashing_replace(src, dst):
        calls.append(dst)
        if len(calls) == crash_at:
            raise _Crash(f"simulated crash before replace #{crash_at} -> {dst}")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", crashing_replace)
    out = tmp_path / "toy"
    with pytest.raises(_Crash):
        convert(toy(), out, ConvertOptions(**OPTIONS))
    monkeypatch.setattr(os, "replace", real_replace)
    with pytest.raises(ConversionError, match="already exists"):
        convert(toy(), out, ConvertOptions(**OPTIONS))
    report = convert(toy(), out, ConvertOptions(**OPTIONS, resume=True))
    assert report.episodes_written == 6
    assert dataset_content(out) == reference[2]


def test_sigkill_mid_conversion_then_resume_is_exact(reference, tmp_path):
    out = tmp_path / "toy"
    process = start_toy_conversion(out, OPTIONS, delay=0.4)
    second_part = out / WORK_DIR / "parts" / "part-00001.tmp"  # parts of 3 items, 0.4 s each
    deadline = time.time() + 120
    while not second_part.exists() and process.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    time.sleep(0.5)  # inside part 1: one item read, its episode possibly half written
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert process.returncode == -signal.SIGKILL
    assert (out / WORK_DIR / "parts" / "part-00000" / "part.json").is_file()
    assert not (out / "meta" / "info.json").exists()
    report = convert(toy(), out, ConvertOptions(**OPTIONS, resume=True))
    assert report.resumed and report.episodes_written == 6
    assert dataset_content(out) == reference[2]


def test_resume_with_other_options_is_refused(tmp_path, monkeypatch):
    real_replace, calls = os.replace, []

    def crash_on_second(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise _Crash()
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", crash_on_second)
    with pytest.raises(_Crash):
        convert(toy(), tmp_path / "toy", ConvertOptions(**OPTIONS))
    monkeypatch.setattr(os, "replace", real_replace)
    with pytest.raises(ConversionError, match="different size"):
        convert(toy(), tmp_path / "toy", ConvertOptions(**{**OPTIONS, "size": 32}, resume=True))


def test_two_workers_give_the_same_dataset(reference, tmp_path, monkeypatch):
    monkeypatch.setattr("dataset_builders.workers.free_cores", lambda: 2)  # two workers run however busy the machine
    out = tmp_path / "toy"
    report = convert(toy(), out, ConvertOptions(**OPTIONS, workers=2))
    assert report.episodes_written == 6 and report.workers_used == 2
    assert dataset_content(out) == reference[2]


def test_without_progress_nothing_draws_a_bar_not_even_lerobots_join(tmp_path, capfd):
    report = convert(toy(), tmp_path / "toy", ConvertOptions(**OPTIONS))
    assert report.parts == 3  # joined by lerobot's aggregate_datasets, which draws bars of its own
    assert "%|" not in capfd.readouterr().err
    import importlib

    import lerobot.datasets.aggregate as aggregate

    datasets_bars = importlib.import_module("datasets.utils.tqdm")
    assert aggregate.tqdm.__name__ == "tqdm" and not datasets_bars.are_progress_bars_disabled()  # both restored


def test_shards_merged_equal_the_unsharded_conversion(reference, tmp_path):
    shards = []
    for index in range(2):
        shard = tmp_path / f"shard{index}"
        convert(toy(), shard, ConvertOptions(**OPTIONS, num_shards=2, shard_index=index))
        shards.append(shard)
    counts = [open_dataset(s).num_episodes for s in shards]
    assert sum(counts) == 6 and all(counts)
    merged = merge_datasets(shards, tmp_path / "merged")
    assert merged.episodes_written == 6 and len(merged.skipped) == 1
    assert (
        merged.items_total == 7 and merged.src == "toy-src" and merged.options["shards"] == 2
    )  # the unsharded conversion's report
    assert dataset_content(tmp_path / "merged") == reference[2]
    assert "- lerobot" in (tmp_path / "merged" / "README.md").read_text()
    with pytest.raises(ConversionError, match="already exists"):
        merge_datasets(shards, tmp_path / "merged")
    with pytest.raises(ConversionError, match="not a LeRobot dataset"):
        merge_datasets([tmp_path], tmp_path / "merged2")


def test_features_follow_the_source_and_bad_episodes_are_skipped(tmp_path):
    report = convert(toy(count=3, cls=ImageOnlySource), tmp_path / "img", ConvertOptions(progress=False, size=32))
    features = open_dataset(tmp_path / "img").meta.features
    assert (
        "observation.state" not in features
        and "action" not in features
        and features["observation.image"]["dtype"] == "video"
    )
    assert report.episodes_written == 3

    class WrongState(ToySource):
        def read_item(self, item):
            for episode in super().read_item(item):
                yield Episode(
                    episode.key,
                    episode.frames,
                    episode.fps,
                    episode.task,
                    state=episode.state[:, :1],
                    action=episode.action,
                )

    wrong = WrongState("src", ToyOptions(count=2))
    report = convert(wrong, tmp_path / "wrong", ConvertOptions(**OPTIONS))
    assert report.episodes_written == 0 and len(report.skipped) == 2
    assert all("state has shape" in entry["reason"] for entry in report.skipped)
    saved = json.loads((tmp_path / "wrong" / "meta" / "conversion_report.json").read_text())
    assert saved["episodes_written"] == 0


def test_bad_options_are_refused(tmp_path):
    for options, message in [
        (dict(size=2), "--size"),
        (dict(size=16, image_format="video"), "--image-format png"),
        (dict(workers=0), "--workers"),
        (dict(num_shards=2, shard_index=2), "--shard-index"),
        (dict(resume=True, overwrite=True), "exclude"),
        (dict(fps=20), "above the source's 10 fps"),
    ]:
        with pytest.raises(ConversionError, match=message):
            convert(
                toy(count=2),
                tmp_path / "bad",
                ConvertOptions(**{"progress": False, "image_format": "png", "size": 16, **options}),
            )
        assert not (tmp_path / "bad" / "meta").exists()


def test_a_second_conversion_into_the_same_out_is_refused(tmp_path):
    import fcntl

    work = tmp_path / "toy" / WORK_DIR
    work.mkdir(parents=True)
    with open(work / "conversion.lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)  # a live conversion holds this
        with pytest.raises(ConversionError, match="another conversion is writing into"):
            convert(toy(), tmp_path / "toy", ConvertOptions(**OPTIONS, resume=True))


@pytest.mark.slow
def test_sigkill_with_workers_then_resume_is_exact(reference, tmp_path):
    """The main process dies while two workers write parts: orphaned workers stop at their next item
    and hold their part's lock until then, so the resumed run never races them."""
    out = tmp_path / "toy"
    options = {**OPTIONS, "items_per_part": 2, "workers": 2}
    process = start_toy_conversion(out, options, delay=0.5)
    first_done = out / WORK_DIR / "parts" / "part-00000"
    deadline = time.time() + 300
    while not first_done.exists() and process.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    report = convert(toy(), out, ConvertOptions(**{**options, "workers": 1}, resume=True))
    assert report.episodes_written == 6
    assert dataset_content(out) == reference[2]
