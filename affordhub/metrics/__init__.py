"""Goal-quality metrics on simulator scenes with held-out objects (`affordhub metrics`).

`make_scenes` draws the scenes (with their real interaction and a bank of reachable configurations),
`score_scene` / `summarize` measure one sampler's goals, `run_metrics` writes the table for several models.
"""

from affordhub.metrics.evaluate import SamplingOptions, run_metrics
from affordhub.metrics.goal_quality import GoalReadback, read_goal, score_goals, score_scene, summarize
from affordhub.metrics.scenes import Scene, make_scenes

__all__ = [
    "GoalReadback",
    "SamplingOptions",
    "Scene",
    "make_scenes",
    "read_goal",
    "run_metrics",
    "score_goals",
    "score_scene",
    "summarize",
]
