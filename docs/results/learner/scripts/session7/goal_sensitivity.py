"""Session 7: does an explored policy's plan depend on its goal? On N frames of its own buffer, the mean absolute
change of the planned chunk (action units) when the goal image is swapped for another episode's, against the
change when the frame and state are swapped (goal kept).

    python goal_sensitivity.py RUN [N]     -> prints JSON
"""

import json
import sys
from pathlib import Path

import numpy as np
import torch

from affordhub.exploration.buffer import EpisodeRecord
from affordhub.policies.affordance import AffordancePolicy
from affordhub.utils.images import to_float

torch.set_num_threads(1)


def main(run: str, n: int = 200) -> None:
    policy = AffordancePolicy.from_pretrained(Path(run) / "policy").eval()
    rng = np.random.default_rng(0)
    files = sorted((Path(run) / "episodes").glob("episode_*.npz"))
    picks = [EpisodeRecord.load(files[i]) for i in rng.integers(len(files), size=2 * n)]

    def plan(frame, state, goal):
        image, goal_image = to_float(frame[None]), to_float(goal[None])
        codes, goal_codes = policy.encode(image), policy.encode(goal_image)
        with torch.no_grad():
            return policy._action_chunk(codes, goal_codes, image, goal_image, torch.from_numpy(state[None]))[0].numpy()

    goal_change, frame_change = [], []
    for a, b in zip(picks[:n], picks[n:]):
        t, u = int(rng.integers(len(a.actions))), int(rng.integers(len(b.actions)))
        base = plan(a.frames[t], a.states[t], a.frames[-1])
        goal_change.append(np.abs(plan(a.frames[t], a.states[t], b.frames[-1]) - base).mean())
        frame_change.append(np.abs(plan(b.frames[u], b.states[u], a.frames[-1]) - base).mean())
    print(json.dumps({"run": run, "pairs": n, "goal_swapped": float(np.mean(goal_change)),
                      "frame_and_state_swapped": float(np.mean(frame_change))}))  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1], *(int(a) for a in sys.argv[2:]))
