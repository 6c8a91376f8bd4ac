"""Session 20: session 19's goal-move statistics (`session19/goal_moves.py`) for the goals an exploration run really
uses, drawn by the explore loop itself (`RolloutContext.round_goals`, rounds of `PER_ROUND` episodes), with
`--goal-clearance CLEARANCE` (0: off). Also how many draws each episode's goal took.

    python goal_moves_redrawn.py MODEL N SEED CLEARANCE ENCODER [OUT.json]
"""

import json
import sys
from collections import Counter
from pathlib import Path

from affordhub.exploration.rollout import ExploreConfig, RolloutContext

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "session19"))
from goal_moves import move_statistics  # noqa: E402

PER_ROUND = 300  # the rows' --episodes-per-round

model, n, seed, clearance, encoder = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
config = ExploreConfig(
    method="ours",
    encoder=encoder,
    goal_model=model,
    episodes=n,
    episodes_per_round=PER_ROUND,
    seed=seed,
    goal_clearance=clearance,
)
context = RolloutContext(config)
goals = [goal for r in range(config.num_rounds) for goal in context.round_goals(r).values()]
context.close()
result = {
    "source": model,
    "episodes": n,
    "seed": seed,
    "goal_clearance": clearance,
    "episodes_per_round": PER_ROUND,
    "draws": dict(sorted(Counter(g.draws for g in goals).items())),
    **move_statistics([g.first_frame for g in goals], [g.image for g in goals]),
}
print(json.dumps(result))
if len(sys.argv) > 6:
    Path(sys.argv[6]).write_text(json.dumps(result, indent=1) + "\n")
