"""The result types of an evaluation: one episode, one task's aggregate, the whole run.

They live apart from the runner that produces them and the report that writes them, so both import them
(and so can any other consumer, e.g. a study over several runs) without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class EpisodeResult:
    """What one episode gave. `success` is the task predicate at the episode's last step (False if unstable)."""

    index: int
    task: str
    goal_index: int | None
    trial: int
    seed: int
    success: bool = False
    ever_success: bool = False  # the predicate held at some step (lerobot-eval's "any" success)
    sum_reward: float = 0.0
    max_reward: float = 0.0
    steps: int = 0
    unstable: bool = False
    unstable_reason: str = ""
    error: str = ""  # an exception in the policy or env; the episode counts as a failure
    video_path: str = ""
    contact_sheet_path: str = ""
    interaction: dict = field(default_factory=dict)  # `affordhub.sim.interaction` stats from the final step's info

    @property
    def failed_to_run(self) -> bool:
        """The episode did not produce an honest score (unstable simulation or an exception)."""
        return self.unstable or bool(self.error)


@dataclass
class TaskSummary:
    """Aggregate of one task: success in percent with its 95% Wilson interval, and what went wrong."""

    task: str
    n_episodes: int
    n_successes: int
    pc_success: float
    ci95: tuple[float, float]
    n_unstable: int
    n_errors: int


@dataclass
class EvalResult:
    """Everything an evaluation produced; the files it wrote are listed by path."""

    policy: str
    tasks: list[str]
    per_task: dict[str, TaskSummary]
    overall: TaskSummary
    episodes: list[EpisodeResult]
    eval_info_path: Path
    results_md_path: Path
    video_paths: list[Path] = field(default_factory=list)
    contact_sheet_paths: list[Path] = field(default_factory=list)
    eval_s: float = 0.0
    n_planned: int = 0  # episodes in the plan; more than len(episodes) when the run was interrupted

    @property
    def interrupted(self) -> bool:
        """Ctrl-C stopped the run: the results cover only the episodes that finished."""
        return len(self.episodes) < self.n_planned

    @property
    def pc_success(self) -> float:
        """Overall success rate in percent, over every episode of every task."""
        return self.overall.pc_success

    @property
    def problem_episodes(self) -> list[EpisodeResult]:
        """Episodes that were unstable or raised; they count as failures."""
        return [ep for ep in self.episodes if ep.failed_to_run]
