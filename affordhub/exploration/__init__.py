"""Goal-guided exploration: explore the simulator with goals from a goal model, learn a policy by hindsight BC.

    from affordhub.exploration import ExploreConfig, evaluate_position_mode, explore, export_dataset
    result = explore(ExploreConfig(method="ours", encoder="runs/prior/policy", goal_model="runs/prior/policy",
                                   episodes=200), out="runs/explore_ours", workers=2)
    evaluate_position_mode(str(result.policy_dir), Path("eval/ours"), episodes=10, seed=0, workers=2, videos=0,
                           progress=True, label="ours")
    export_dataset("runs/explore_ours")   # the explored episodes as a LeRobot dataset

- `explore` runs rounds of K episodes with the current policy, then M relabelled behaviour-cloning updates of its
  action head (`loop`), resumable and the same for any number of workers; `ExploreConfig` holds every option,
  `METHODS` the explorers (the rows of Table II: goals from a goal model, oracle goals, no goals, curiosity).
- The parts: the scene (`world`), one episode (`rollout`), the waypoint chunks of epsilon-greedy exploration
  (`waypoints`), the replay buffer on disk (`buffer`), hindsight relabelling (`relabel`), the BC learner
  (`learner`, with `augment`'s shifted scenes), the curiosity explorer (`curiosity`).
- After a run: `evaluate_position_mode` scores a policy on the tasks' test goals, `exploration_statistics` says
  what the explored episodes touched (`report`), `export_dataset` writes them as a LeRobot dataset.

The names below load their module on first use, so importing this package (or `affordhub.exploration.evaluation`)
loads neither torch nor MuJoCo.
"""

import importlib

_EXPORTS = {
    "ExploreConfig": "rollout",
    "METHODS": "rollout",
    "ExploreError": "loop",
    "ExploreResult": "loop",
    "explore": "loop",
    "evaluate_position_mode": "evaluation",
    "exploration_statistics": "report",
    "export_dataset": "dataset",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"affordhub.exploration.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
