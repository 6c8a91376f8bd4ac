"""Session 12: a trained policy's BC loss (waypoint-chunk tuples, final-frame goals, no shift) on episodes
[FIRST, LAST) of another run's buffer, which it never trained on: `BehaviourCloning.heldout_loss`, 16 batches of 128.

    python heldout.py POLICY_DIR RUN FIRST LAST      -> prints JSON
"""
import json, sys
from pathlib import Path
import torch
from affordhub.exploration.buffer import EpisodeRecord
from affordhub.exploration.learner import BehaviourCloning
from affordhub.policies.affordance import AffordancePolicy

torch.set_num_threads(1)


def main(policy_dir, run, first, last):
    policy = AffordancePolicy.from_pretrained(policy_dir)
    policy.eval()
    episodes = [EpisodeRecord.load(Path(run) / "episodes" / f"episode_{i:06d}.npz") for i in range(int(first), int(last))]
    bc = BehaviourCloning(policy, 1e-3, 128, "final", bc_tuples="waypoint")
    loss = bc.heldout_loss(episodes, torch.Generator().manual_seed(0), batches=16)
    print(json.dumps({"policy": policy_dir, "run": run, "episodes": [int(first), int(last)], "heldout_loss": loss}))


if __name__ == "__main__":
    main(*sys.argv[1:])
