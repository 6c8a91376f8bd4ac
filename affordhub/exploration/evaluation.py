"""Evaluating explored policies: the Panda tasks' test goals in position mode, as Table II and the demo score them.

    summary = evaluate_position_mode("runs/explore_ours/policy", Path("eval/ours"), episodes=10, seed=0, workers=2,
                                     videos=1, progress=True, label="ours")
    record_evaluation_in_card("runs/explore_ours/policy", summary, episodes_per_goal=10)

A policy trained by exploration outputs absolute end-effector targets (`action_mode="position"`), so it runs in
position mode, `EVAL_EPISODE_STEPS` actions per episode (the scripted expert needs 5-16), through the ordinary
evaluator (`affordhub.evaluation.evaluate`): eval_info.json in lerobot-eval's shape, results.md, videos.
"""

from __future__ import annotations

import json
from pathlib import Path

from affordhub.evaluation.envs import POSITION_EPISODE_STEPS

EVAL_EPISODE_STEPS = POSITION_EPISODE_STEPS  # position-mode steps per evaluation episode


def evaluate_position_mode(
    policy: str, out: Path, episodes: int, seed: int, workers: int, videos: int, progress: bool, label: str
) -> dict:
    """Evaluate `policy` on every task's test goals in position mode, `EVAL_EPISODE_STEPS` steps per episode
    (`episodes` trials per goal); returns the per-task and overall successes (eval_info.json is under `out`)."""
    from affordhub.evaluation import evaluate
    from affordhub.sim import TASK_NAMES

    result = evaluate(
        policy,
        list(TASK_NAMES),
        episodes=episodes,
        seed=seed,
        workers=workers,
        out=out,
        videos=videos,
        progress=progress,
        overwrite=True,
        label=label,
        action_mode="position",
    )
    return {
        "eval_info": str(result.eval_info_path),
        "tasks": {
            task: {"successes": s.n_successes, "episodes": s.n_episodes, "pc_success": s.pc_success}
            for task, s in result.per_task.items()
        },
        "overall": {
            "successes": result.overall.n_successes,
            "episodes": result.overall.n_episodes,
            "pc_success": result.pc_success,
        },
        "videos": [str(p) for p in result.video_paths],
        "problems": len(result.problem_episodes),
    }


def record_evaluation_in_card(
    policy_dir: str | Path, evaluation: dict, episodes_per_goal: int, budget: str | None = None
) -> None:
    """Write an explored policy's success on the test goals (`evaluate_position_mode`'s summary; the card's
    "Table II row") and, for a policy trained by `experiment table2`, its `budget` into the folder's training
    metadata and model card."""
    from affordhub.policies.affordance import AffordancePolicy
    from affordhub.policies.affordance.model_card import render_model_card
    from affordhub.sim import TASK_NAMES

    policy_dir = Path(policy_dir)
    metadata = json.loads((policy_dir / "training_metadata.json").read_text())
    if budget is not None:
        metadata["exploration"]["budget"] = budget
    metadata["exploration"]["table2_row"] = {
        "episodes_per_goal": episodes_per_goal,
        "tasks": {t: f"{evaluation['tasks'][t]['pc_success']:.0f}%" for t in TASK_NAMES},
        "overall": f"{evaluation['overall']['pc_success']:.0f}%",
    }
    (policy_dir / "training_metadata.json").write_text(json.dumps(metadata, indent=2))
    config = AffordancePolicy.config_class.from_pretrained(str(policy_dir))
    render_model_card(config, metadata).save(str(policy_dir / "README.md"))
