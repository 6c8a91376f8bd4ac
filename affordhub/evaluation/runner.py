"""The evaluation runner: test-goal episodes of a policy on the Panda tasks, in one or several processes.

An evaluation is a fixed plan of episodes, one per (task, test goal, trial), each with a seed derived
only from (--seed, task, goal, trial) (`stats.episode_seed`). Each episode resets the env with its seed
and the policy with the same seed, so its result does not depend on the worker count, the worker that
runs it, or what ran before it. Workers are `spawn`ed processes (MuJoCo's EGL context and torch do not
survive `fork`), each building its envs and loading its policy lazily, once.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterable, Iterator
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affordhub.errors import AffordhubError
from affordhub.evaluation.envs import EnvSuite, PandaSuite
from affordhub.evaluation.policies import BUILTIN_POLICIES, PolicySpec, check_action_mode, parse_policy_spec
from affordhub.evaluation.report import eval_info, summarize, write_eval_info, write_results_md
from affordhub.evaluation.results import EpisodeResult, EvalResult
from affordhub.evaluation.stats import episode_seed
from affordhub.utils.files import prepare_output_dir
from affordhub.utils.pool import one_math_thread, spawn_pool, workers_ignore_ctrl_c


class EvalError(AffordhubError, ValueError):
    """A user error in the evaluation request (unknown task, bad counts, existing results)."""


@dataclass(frozen=True)
class EpisodeSpec:
    """One planned episode. `goal_index=None` means a randomized goal; `record` asks for a video."""

    index: int
    task: str
    goal_index: int | None
    trial: int
    seed: int
    record: bool = False


def plan_episodes(
    tasks: list[str], goals_per_task: dict[str, int], episodes: int, seed: int, videos: int, random_goals: bool = False
) -> list[EpisodeSpec]:
    """The ordered episode plan: per task, `episodes` trials of each test goal (or `episodes` random goals).

    Videos go to the first `videos` episodes of each task taken trial-major (trial 0 of every goal first),
    so two videos show the two test goals.
    """
    plan: list[EpisodeSpec] = []
    for task in tasks:
        goal_indices: list[int | None] = [None] if random_goals else list(range(goals_per_task[task]))
        cells = [(goal, trial) for goal in goal_indices for trial in range(episodes)]
        recorded = set(sorted(cells, key=lambda cell: (cell[1], -1 if cell[0] is None else cell[0]))[:videos])
        for goal, trial in cells:
            plan.append(
                EpisodeSpec(
                    index=len(plan),
                    task=task,
                    goal_index=goal,
                    trial=trial,
                    seed=episode_seed(seed, task, goal, trial),
                    record=(goal, trial) in recorded,
                )
            )
    return plan


def episode_stem(spec: EpisodeSpec) -> str:
    """File stem of an episode's video / contact sheet, e.g. `push_goal0_trial03`."""
    goal = "random" if spec.goal_index is None else f"goal{spec.goal_index}"
    return f"{spec.task}_{goal}_trial{spec.trial:02d}"


class EpisodeRunner:
    """Runs planned episodes in this process: builds envs per (task, goal) and the policy on first use."""

    def __init__(self, policy_spec: PolicySpec, suite: EnvSuite, video_dir: Path | None, policy=None):
        self.policy_spec = policy_spec
        self.suite = suite
        self.video_dir = video_dir
        self._policy = policy
        self._envs: dict[tuple[str, int | None], object] = {}

    def env(self, task: str, goal_index: int | None):
        """The cached env of (task, goal), built on first use."""
        key = (task, goal_index)
        if key not in self._envs:
            self._envs[key] = self.suite.make_env(
                task, goal_index, self.policy_spec.image_size, action_mode=self.policy_spec.action_mode
            )
        return self._envs[key]

    def _drop_env(self, key: tuple[str, int | None]) -> None:
        env = self._envs.pop(key, None)
        if env is not None:
            env.close()

    def close(self) -> None:
        """Close every env this runner built."""
        for key in list(self._envs):
            self._drop_env(key)

    def run(self, spec: EpisodeSpec) -> EpisodeResult:
        """Run one episode; exceptions and unstable simulations are reported in the result, not raised."""
        result = EpisodeResult(
            index=spec.index, task=spec.task, goal_index=spec.goal_index, trial=spec.trial, seed=spec.seed
        )
        try:
            if self._policy is None:
                self._policy = self.policy_spec.build(self.suite)
            self._run(spec, self.env(spec.task, spec.goal_index), result)
        except Exception as err:  # one broken episode must not lose the rest of the evaluation
            result.success = False
            result.error = f"{type(err).__name__}: {err}"
        if result.failed_to_run:  # never reuse a simulation that blew up
            self._drop_env((spec.task, spec.goal_index))
        return result

    def _run(self, spec: EpisodeSpec, env, result: EpisodeResult) -> None:
        policy = self._policy
        obs, info = env.reset(seed=spec.seed)
        policy.reset(env, spec.seed)
        recorder = _Recorder(env, self.video_dir, spec) if spec.record and self.video_dir is not None else None
        success = bool(info.get("is_success", False))
        ever_success = success
        rewards = []
        try:
            if recorder:
                recorder.add(obs, 0, success)
            for step in itertools.count(1):  # until the env terminates or its TimeLimit truncates
                obs, reward, terminated, truncated, info = env.step(policy.act(obs, spec.task))
                rewards.append(float(reward))
                success = bool(info.get("is_success", False))
                ever_success |= success
                result.steps = step
                if recorder:
                    recorder.add(obs, step, success)
                if info.get("unstable", False):
                    result.unstable = True
                    result.unstable_reason = str(info.get("unstable_reason", "")) or "unstable simulation"
                    break
                if terminated or truncated:
                    break
        except BaseException:
            if recorder:
                recorder.abort()
            raise
        result.success = success and not result.unstable
        result.ever_success = ever_success and not result.unstable
        result.interaction = dict(info.get("interaction", {}))
        result.sum_reward = float(np.sum(rewards)) if rewards else 0.0
        result.max_reward = float(np.max(rewards)) if rewards else 0.0
        if recorder:
            result.video_path, result.contact_sheet_path = recorder.close(obs["goal_image"])


class _Recorder:
    """One episode's mp4 (observation | goal | side camera) and its contact sheet."""

    def __init__(self, env, video_dir: Path, spec: EpisodeSpec):
        from affordhub.evaluation.video import Mp4Writer

        self.env = env
        self.stem = video_dir / episode_stem(spec)
        self.writer = Mp4Writer(self.stem.with_suffix(".mp4"), int(env.metadata.get("render_fps", 10)))
        self.observations: list[np.ndarray] = []

    def add(self, obs: dict, step: int, success: bool) -> None:
        from affordhub.evaluation.video import compose_frame

        self.observations.append(obs["pixels"])
        caption = f"step {step}" + ("  success" if success else "")
        self.writer.add(compose_frame(obs["pixels"], obs["goal_image"], self.env.render(), caption))

    def close(self, goal_image: np.ndarray) -> tuple[str, str]:
        from affordhub.evaluation.video import write_contact_sheet

        sheet = write_contact_sheet(self.observations, goal_image, self.stem.with_suffix(".png"))
        return str(self.writer.close()), str(sheet)

    def abort(self) -> None:
        self.writer.abort()


# ---- worker processes -------------------------------------------------------------------------------

_WORKER: EpisodeRunner | None = None


def _init_worker(policy_spec: PolicySpec, suite: EnvSuite, video_dir: Path | None) -> None:
    global _WORKER
    try:  # one math thread per worker: the workers are the parallelism
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    _WORKER = EpisodeRunner(policy_spec, suite, video_dir)


def _run_in_worker(spec: EpisodeSpec) -> EpisodeResult:
    return _WORKER.run(spec)


def run_episodes(plan: list[EpisodeSpec], runner: EpisodeRunner, workers: int) -> Iterator[EpisodeResult]:
    """Yield the result of every planned episode (in completion order) using `workers` processes.

    With one worker the episodes run in this process on `runner`; with more, in spawned processes that
    rebuild their own runner from its policy spec and suite. A dead worker fails only its episodes.
    """
    if workers <= 1:
        with one_math_thread():  # as a worker has; beside another stage, torch's threads would fight for the cores
            for spec in plan:
                yield runner.run(spec)
        return
    pool = spawn_pool(min(workers, len(plan)), _init_worker, (runner.policy_spec, runner.suite, runner.video_dir))
    try:
        with workers_ignore_ctrl_c():  # workers are spawned during the submits
            futures = {pool.submit(_run_in_worker, spec): spec for spec in plan}
        for future in as_completed(futures):
            spec = futures[future]
            try:
                yield future.result()
            except Exception as err:  # BrokenProcessPool and friends: the worker itself died
                yield EpisodeResult(
                    index=spec.index,
                    task=spec.task,
                    goal_index=spec.goal_index,
                    trial=spec.trial,
                    seed=spec.seed,
                    error=f"worker process failed: {type(err).__name__}: {err}",
                )
    finally:  # on Ctrl-C or an error, drop the queued episodes instead of running them all first
        pool.shutdown(wait=True, cancel_futures=True)


# ---- the public entry point -------------------------------------------------------------------------


def validate_tasks(tasks: Iterable[str], suite: EnvSuite) -> list[str]:
    """The requested task names, checked against the suite (raises `EvalError` naming the valid ones)."""
    tasks = [t.strip() for t in tasks if t.strip()]
    known = suite.task_names()
    unknown = [t for t in tasks if t not in known]
    if unknown:
        raise EvalError(f"unknown task(s) {', '.join(unknown)}; valid tasks: {', '.join(known)}")
    if not tasks:
        raise EvalError(f"no task given; valid tasks: {', '.join(known)}")
    if len(set(tasks)) != len(tasks):
        raise EvalError(f"task listed twice in {','.join(tasks)}")
    return tasks


def _policy_folder(policy_spec: PolicySpec | str) -> str:
    """The local folder a `--policy` reads ("" for the built-in policies), which OUT must stay apart from."""
    if isinstance(policy_spec, PolicySpec):
        return policy_spec.directory
    return "" if policy_spec in BUILTIN_POLICIES else policy_spec


def evaluate(
    policy_spec: str | PolicySpec,
    tasks: list[str],
    episodes: int,
    seed: int,
    workers: int,
    out: Path,
    videos: int = 2,
    progress: bool = True,
    *,
    device: str = "cpu",
    random_goals: bool = False,
    label: str | None = None,
    overwrite: bool = False,
    suite: EnvSuite | None = None,
    action_mode: str | None = None,
) -> EvalResult:
    """Evaluate a policy on the test goals of `tasks` and write `out/eval_info.json`, `out/results.md`, videos.

    `policy_spec`: "scripted", "random", a local `save_pretrained` directory or a Hub repo id (or a parsed
    `PolicySpec`). `episodes` trials per test goal (the paper: 2 goals x 10); `random_goals` instead runs
    `episodes` randomized goals per task. `videos` episodes per task get an mp4 and a PNG contact sheet.
    `action_mode`: the env's action mode; None takes the policy's own (`parse_policy_spec`), a different one
    is refused.
    Raises `EvalError` / `PolicyLoadError` before running anything for bad requests. On Ctrl-C the episodes
    that finished are still written (marked interrupted) and returned; `KeyboardInterrupt` if none had.
    """
    suite = suite or PandaSuite()
    tasks = validate_tasks(tasks, suite)
    if episodes < 1 or workers < 1 or videos < 0:
        raise EvalError(f"--episodes ({episodes}) and --workers ({workers}) must be >= 1 and --videos ({videos}) >= 0")
    out = Path(out)
    prepare_output_dir(
        out,
        inputs=[_policy_folder(policy_spec)],
        overwrite=overwrite,
        can_resume=False,
        occupied=lambda out: (out / "eval_info.json").exists(),
        delete_on_overwrite=False,
        error=EvalError,
    )  # --overwrite replaces the files, keeps the rest
    if isinstance(policy_spec, PolicySpec):
        spec = policy_spec
        check_action_mode(spec.action_mode, action_mode, f"--policy {spec.source or spec.kind}")
    else:
        spec = parse_policy_spec(policy_spec, device, label, action_mode)
    policy = spec.build(suite)  # loads weights now: a broken checkpoint fails before any episode
    runner = EpisodeRunner(spec, suite, out / "videos", policy=policy if workers == 1 else None)
    del policy  # with workers, each loads its own copy
    goals = {}
    for task in tasks:
        try:
            goals[task] = int(runner.env(task, 0).unwrapped.task.num_test_goals)
        except Exception as err:  # e.g. no OpenGL platform for rendering: a setup problem, not a result
            lines = str(err).splitlines()
            raise EvalError(
                f"cannot build the {task!r} environment: {type(err).__name__}: {lines[0] if lines else ''}"
            ) from err
    plan = plan_episodes(tasks, goals, episodes, seed, videos, random_goals)
    if workers > 1:
        runner.close()  # the workers build their own envs

    from tqdm import tqdm

    started = time.perf_counter()
    results: list[EpisodeResult] = []
    bar = tqdm(total=len(plan), desc=f"eval {spec.label}", unit="ep", disable=not progress)
    episodes_run = run_episodes(plan, runner, workers)
    try:
        for result in episodes_run:
            results.append(result)
            bar.update()
            bar.set_postfix(success=f"{100 * np.mean([r.success for r in results]):.0f}%")
    except KeyboardInterrupt:  # keep what finished: written below, marked interrupted (fewer than planned)
        if not results:
            raise
    finally:
        episodes_run.close()
        bar.close()
        runner.close()
    eval_s = time.perf_counter() - started
    results.sort(key=lambda r: r.index)

    tasks_run = [task for task in tasks if any(r.task == task for r in results)]
    per_task, overall = summarize(results, tasks_run)
    info = eval_info(
        spec,
        results,
        tasks_run,
        per_task,
        overall,
        goals,
        episodes=episodes,
        seed=seed,
        workers=workers,
        random_goals=random_goals,
        eval_s=eval_s,
        n_planned=len(plan),
    )
    out.mkdir(parents=True, exist_ok=True)
    eval_info_path = write_eval_info(info, out / "eval_info.json")
    results_md_path = write_results_md([info], out / "results.md")
    return EvalResult(
        policy=spec.label,
        tasks=tasks_run,
        per_task=per_task,
        overall=overall,
        episodes=results,
        eval_info_path=eval_info_path,
        results_md_path=results_md_path,
        video_paths=[Path(r.video_path) for r in results if r.video_path],
        contact_sheet_paths=[Path(r.contact_sheet_path) for r in results if r.contact_sheet_path],
        eval_s=eval_s,
        n_planned=len(plan),
    )
