"""Goal-reaching evaluation of policies on the MuJoCo Panda tasks (the paper's Table II, in simulation).

    from affordhub.evaluation import evaluate
    result = evaluate("scripted", ["push", "pick_place", "stack"], episodes=10, seed=0, workers=2, out=Path("eval"))
    result.pc_success, result.per_task["push"].ci95, result.eval_info_path

Its modules import only numpy at the top (`lerobot_env` excepted); torch / lerobot / mujoco load when a
policy or env is built.
`affordhub.evaluation.lerobot_env` registers the same envs with `lerobot-eval` (`--env.type=affordhub`).
"""

from affordhub.evaluation.policies import PolicyLoadError, PolicySpec, parse_policy_spec
from affordhub.evaluation.report import format_results_table, write_results_md
from affordhub.evaluation.results import EpisodeResult, EvalResult, TaskSummary
from affordhub.evaluation.runner import EvalError, evaluate
from affordhub.evaluation.stats import episode_seed, wilson_interval

__all__ = [
    "EpisodeResult",
    "EvalError",
    "EvalResult",
    "PolicyLoadError",
    "PolicySpec",
    "TaskSummary",
    "episode_seed",
    "evaluate",
    "format_results_table",
    "parse_policy_spec",
    "wilson_interval",
    "write_results_md",
]
