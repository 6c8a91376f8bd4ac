"""The evaluation runner on the fake suite: statistics, seeds, plan, results, robustness, interrupts, media."""

from __future__ import annotations

import json
import math

import av
import cv2
import numpy as np
import pytest
import torch
from test_eval_fakes import FakeSuite

from affordhub.evaluation import (
    EvalError,
    episode_seed,
    evaluate,
    format_results_table,
    wilson_interval,
    write_results_md,
)
from affordhub.evaluation.runner import plan_episodes, run_episodes
from affordhub.evaluation.stats import Z_95

TASKS = ["push", "pick_place"]


def _wilson_by_bisection(k: int, n: int) -> tuple[float, float]:
    """The interval's definition: every p with |k/n - p| <= z * sqrt(p (1 - p) / n), solved numerically."""
    inside = lambda p: abs(k / n - p) <= Z_95 * math.sqrt(p * (1 - p) / n) + 1e-15  # noqa: E731

    def edge(lo, hi):  # lo is outside, hi inside (or the reverse); bisect to the boundary
        for _ in range(200):
            mid = (lo + hi) / 2
            lo, hi = (lo, mid) if inside(mid) == inside(hi) else (mid, hi)
        return (lo + hi) / 2

    p_hat = k / n
    low = 0.0 if k == 0 else edge(0.0, p_hat)
    high = 1.0 if k == n else edge(1.0, p_hat)
    return low, high


@pytest.mark.parametrize(("k", "n"), [(0, 20), (14, 20), (20, 20), (1, 3), (7, 10), (50, 100)])
def test_wilson_interval_matches_its_definition(k, n):
    low, high = wilson_interval(k, n)
    ref_low, ref_high = _wilson_by_bisection(k, n)
    assert low == pytest.approx(ref_low, abs=1e-9) and high == pytest.approx(ref_high, abs=1e-9)
    assert 0 <= low <= k / n <= high <= 1


def test_wilson_interval_rejects_bad_counts():
    with pytest.raises(ValueError):
        wilson_interval(3, 2)
    with pytest.raises(ValueError):
        wilson_interval(0, 0)


def test_episode_seeds_depend_only_on_their_key():
    seeds = {episode_seed(0, t, g, i) for t in TASKS for g in (None, 0, 1) for i in range(10)}
    assert len(seeds) == 2 * 3 * 10 and all(0 <= s < 2**31 for s in seeds)
    assert episode_seed(5, "push", 1, 3) == episode_seed(5, "push", 1, 3) != episode_seed(6, "push", 1, 3)


def test_plan_covers_every_goal_and_records_trial_zero_of_each_goal():
    plan = plan_episodes(TASKS, {"push": 2, "pick_place": 2}, episodes=3, seed=0, videos=2)
    assert len(plan) == 12 and [p.index for p in plan] == list(range(12))
    assert {(p.task, p.goal_index) for p in plan} == {(t, g) for t in TASKS for g in (0, 1)}
    recorded = [(p.task, p.goal_index, p.trial) for p in plan if p.record]
    assert recorded == [("push", 0, 0), ("push", 1, 0), ("pick_place", 0, 0), ("pick_place", 1, 0)]
    # A task's plan does not depend on which other tasks are evaluated.
    alone = plan_episodes(["pick_place"], {"pick_place": 2}, episodes=3, seed=0, videos=2)
    assert [p.seed for p in alone] == [p.seed for p in plan if p.task == "pick_place"]


def _run(tmp_path, policy="scripted", workers=1, suite=FakeSuite(), **kw):
    kw = {"episodes": 2, "seed": 0, "videos": 1, **kw}
    return evaluate(policy, TASKS, workers=workers, out=tmp_path, progress=False, suite=suite, **kw)


def test_episodes_in_the_main_process_run_on_one_math_thread_as_a_worker_does():
    """With one worker the episodes run in this process; torch must not spread them over the cores (two such
    evaluations side by side then oversubscribe them), and the caller's thread count comes back afterwards."""

    class ThreadCountRunner:
        def run(self, spec):
            return torch.get_num_threads()

    torch.set_num_threads(2)  # tests/conftest.py restores the count
    assert list(run_episodes(["a", "b"], ThreadCountRunner(), workers=1)) == [1, 1]
    assert torch.get_num_threads() == 2
    episodes = run_episodes(["a", "b"], ThreadCountRunner(), workers=1)
    next(episodes)
    episodes.close()  # an evaluation stopped early (Ctrl-C) restores it too
    assert torch.get_num_threads() == 2


def test_scripted_succeeds_random_fails_and_eval_info_has_lerobot_shape(tmp_path):
    scripted = _run(tmp_path / "scripted")
    random = _run(tmp_path / "random", policy="random")
    assert scripted.pc_success == 100.0 and random.pc_success == 0.0
    info = json.loads(scripted.eval_info_path.read_text())
    assert set(info) >= {"per_task", "per_group", "overall", "per_episode", "config", "policy"}
    assert [(e["task_group"], e["task_id"]) for e in info["per_task"]] == [(t, g) for t in TASKS for g in (0, 1)]
    assert set(info["per_task"][0]["metrics"]) == {"sum_rewards", "max_rewards", "successes", "video_paths"}
    assert (
        info["per_task"][1]["aggregated"]["pc_success"] == 100.0
        and info["per_task"][1]["aggregated"]["n_episodes"] == 2
    )
    for group in [*info["per_group"].values(), info["overall"]]:
        assert {
            "avg_sum_reward",
            "avg_max_reward",
            "pc_success",
            "n_episodes",
            "video_paths",
            "ci95_low",
            "ci95_high",
        } <= set(group)
    assert info["overall"]["n_episodes"] == 8 and info["overall"]["eval_s"] > 0
    assert info["interrupted"] is False and info["n_planned_episodes"] == 8 and not scripted.interrupted
    episode = info["per_episode"][0]
    assert {
        "episode_ix",
        "sum_reward",
        "max_reward",
        "success",
        "seed",
        "task",
        "goal_index",
        "trial",
        "unstable",
        "unstable_reason",
        "error",
        "steps",
    } <= set(episode)
    assert episode["seed"] == episode_seed(0, "push", 0, 0)
    # Summary figures agree with the per-episode records.
    assert info["per_group"]["push"]["pc_success"] == 100.0 * np.mean(
        [e["success"] for e in info["per_episode"] if e["task"] == "push"]
    )
    low, high = wilson_interval(4, 4)
    assert info["per_group"]["push"]["ci95_low"] == pytest.approx(100 * low)
    table = format_results_table([info, json.loads(random.eval_info_path.read_text())])
    assert "| scripted | 100% [51, 100] (4/4)" in table and "| random | 0% [0, 49] (0/4)" in table
    assert "scripted, per goal: Pushing goal 0: 2/2, Pushing goal 1: 2/2" in scripted.results_md_path.read_text()
    assert "[videos/push_goal0_trial00.mp4](videos/push_goal0_trial00.mp4)" in scripted.results_md_path.read_text()
    # A merged report elsewhere links to each run's own videos.
    merged = write_results_md([info], tmp_path / "merged.md").read_text()
    assert "[scripted/videos/push_goal0_trial00.mp4](scripted/videos/push_goal0_trial00.mp4)" in merged


def test_same_seed_repeats_and_another_seed_differs(tmp_path):
    first = _run(tmp_path / "a", policy="random", videos=0)
    again = _run(tmp_path / "b", policy="random", videos=0)
    other = _run(tmp_path / "c", policy="random", videos=0, seed=1)
    assert [e.sum_reward for e in first.episodes] == [e.sum_reward for e in again.episodes]
    assert [e.sum_reward for e in first.episodes] != [e.sum_reward for e in other.episodes]


def test_unstable_and_crashing_episodes_are_reported_and_count_as_failures(tmp_path):
    unstable_seed, crash_seed = episode_seed(0, "push", 0, 1), episode_seed(0, "pick_place", 1, 0)
    suite = FakeSuite(unstable_seeds=(unstable_seed,), crash_seeds=(crash_seed,))
    result = _run(tmp_path, suite=suite, videos=2)
    by_seed = {e.seed: e for e in result.episodes}
    assert by_seed[unstable_seed].unstable and not by_seed[unstable_seed].success
    assert by_seed[unstable_seed].unstable_reason == "NaN in qpos" and by_seed[unstable_seed].steps == 3
    assert "fake simulator crash" in by_seed[crash_seed].error and not by_seed[crash_seed].success
    assert {e.seed for e in result.problem_episodes} == {unstable_seed, crash_seed}
    # The other episodes were unaffected (the env was rebuilt after each blow-up).
    assert sum(e.success for e in result.episodes) == 6
    assert result.per_task["push"].n_unstable == 1 and result.per_task["pick_place"].n_errors == 1
    text = result.results_md_path.read_text()
    assert "unstable: NaN in qpos" in text and "fake simulator crash" in text
    # The crashed episode was being recorded: its half-written video is removed, the others are complete.
    assert by_seed[crash_seed].video_path == "" and not list((tmp_path / "videos").glob("*partial*"))
    assert len(list((tmp_path / "videos").glob("*.mp4"))) == 3


def test_videos_and_contact_sheets_are_written_and_decodable(tmp_path):
    result = _run(tmp_path, videos=2, episodes=1)
    assert len(result.video_paths) == 4 and len(result.contact_sheet_paths) == 4
    episode = next(e for e in result.episodes if e.video_path)
    with av.open(episode.video_path) as container:
        stream = container.streams.video[0]
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
        assert stream.codec_context.name == "h264"
    assert len(frames) == episode.steps + 1
    height, width = frames[0].shape[:2]
    assert height >= 192 and width > 3 * 192 and height % 2 == 0 == width % 2  # obs | goal | side, upscaled
    sheet = cv2.imread(episode.contact_sheet_path)
    assert sheet is not None and sheet.shape[0] == 64 * 3


def test_bad_requests_fail_before_running(tmp_path):
    with pytest.raises(EvalError, match="unknown task.*valid tasks: push, pick_place"):
        evaluate("scripted", ["push", "fly"], 1, 0, 1, tmp_path, suite=FakeSuite())
    with pytest.raises(EvalError, match="episodes"):
        evaluate("scripted", ["push"], 0, 0, 1, tmp_path, suite=FakeSuite())
    _run(tmp_path, episodes=1, videos=0)
    with pytest.raises(EvalError, match="exists"):
        _run(tmp_path, episodes=1, videos=0)
    assert _run(tmp_path, episodes=1, videos=0, overwrite=True).pc_success == 100.0


def test_random_goal_variant_runs_episodes_randomized_goals(tmp_path):
    result = _run(tmp_path, random_goals=True, episodes=3, videos=0)
    assert len(result.episodes) == 6 and {e.goal_index for e in result.episodes} == {None}
    info = json.loads(result.eval_info_path.read_text())
    assert info["config"]["random_goals"] and {e["task_id"] for e in info["per_task"]} == {-1}


class _BrokenSuite(FakeSuite):
    def make_env(self, task, goal_index, image_size, action_mode="delta"):
        raise RuntimeError("no OpenGL platform could be loaded\nsecond line")


def test_an_env_that_cannot_be_built_is_a_one_line_error(tmp_path):
    with pytest.raises(
        EvalError, match="cannot build the 'push' environment: RuntimeError: no OpenGL platform could be loaded$"
    ):
        evaluate("scripted", ["push"], 1, 0, 1, tmp_path / "out", suite=_BrokenSuite())
    assert not (tmp_path / "out").exists()


def test_ctrl_c_keeps_the_finished_episodes_marked_interrupted(tmp_path):
    fourth = episode_seed(0, "push", 1, 1)  # plan order: push g0 t0, g0 t1, g1 t0, g1 t1, ...
    result = _run(tmp_path / "late", suite=FakeSuite(interrupt_seeds=(fourth,)), videos=0)
    assert result.interrupted and len(result.episodes) == 3 and result.n_planned == 8
    assert result.tasks == ["push"] and result.per_task["push"].n_episodes == 3
    info = json.loads(result.eval_info_path.read_text())
    assert info["interrupted"] and info["n_planned_episodes"] == 8 and info["overall"]["n_episodes"] == 3
    assert "interrupted**, 3 of 8 planned episodes ran" in result.results_md_path.read_text()
    first = episode_seed(0, "push", 0, 0)
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path / "early", suite=FakeSuite(interrupt_seeds=(first,)), videos=0)
    assert not (tmp_path / "early").exists()
