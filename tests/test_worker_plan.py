"""Conversion workers and local ranks are sized from the free cores: never more processes than free cores, each
video encoder with its share of them, a one-line note when fewer run than were asked for, the same dataset."""

import pytest
from test_builders_helpers import dataset_content
from test_builders_writer import OPTIONS, toy

from dataset_builders import workers
from dataset_builders.conversion import ConvertOptions
from dataset_builders.distributed import ExecutorOptions, local_rank_plan, run_pipeline
from dataset_builders.workers import plan_workers
from dataset_builders.writer import convert


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "toy"
    convert(toy(), out, ConvertOptions(**OPTIONS))
    return dataset_content(out)


def test_the_plan_runs_at_most_one_worker_per_free_core_and_per_part():
    assert plan_workers(2, parts=3, cores=1).workers == 1
    assert "running 1 of the 2 workers" in plan_workers(2, parts=3, cores=1).note
    two = plan_workers(2, parts=3, cores=2)
    assert (two.workers, two.encoder_threads, two.note) == (2, 1, None)
    assert plan_workers(2, parts=3, cores=8).encoder_threads == 4  # the free cores shared among the encoders
    assert plan_workers(4, parts=2, cores=8).workers == 2
    assert plan_workers(1, parts=3, cores=8).encoder_threads is None  # one process: the codec's default


@pytest.mark.parametrize("free, used", [(1, 1), (2, 2)])
def test_workers_follow_the_free_cores_and_the_report_says_so(reference, tmp_path, monkeypatch, capfd, free, used):
    monkeypatch.setattr(workers, "free_cores", lambda: free)
    report = convert(toy(), tmp_path / "toy", ConvertOptions(**OPTIONS, workers=2))
    note_lines = [line for line in capfd.readouterr().err.splitlines() if "workers asked for" in line]
    assert report.workers_used == used
    if used < 2:
        assert note_lines == [report.workers_note] and "free cores: 1" in report.workers_note
    else:
        assert note_lines == [] and report.workers_note == ""
    assert dataset_content(tmp_path / "toy") == reference


def test_two_video_encoders_sharing_the_cores_write_the_same_dataset(tmp_path, monkeypatch):
    options = {**OPTIONS, "image_format": "video", "size": 32}
    convert(toy(), tmp_path / "one", ConvertOptions(**options))
    monkeypatch.setattr(workers, "free_cores", lambda: 2)
    report = convert(toy(), tmp_path / "two", ConvertOptions(**options, workers=2))
    assert report.workers_used == 2
    assert dataset_content(tmp_path / "two") == dataset_content(tmp_path / "one")


def test_local_ranks_at_once_follow_the_free_cores(reference, tmp_path, monkeypatch):
    monkeypatch.setattr(workers, "free_cores", lambda: 1)
    assert local_rank_plan(ExecutorOptions(tasks=2, workers=2)).workers == 1
    report = run_pipeline(toy(), tmp_path / "toy", ConvertOptions(**OPTIONS), ExecutorOptions(tasks=2, workers=2))
    assert report.workers_used == 1 and "running 1 of the 2 workers" in report.workers_note
    assert dataset_content(tmp_path / "toy") == reference
    monkeypatch.setattr(workers, "free_cores", lambda: 2)
    assert local_rank_plan(ExecutorOptions(tasks=2, workers=2)).workers == 2
