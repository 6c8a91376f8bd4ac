"""Session 11: how well a run's policy fits its own buffer's chunks, per recorded chunk source (`chunk_starts`):
mean absolute error (action units per waypoint, x y z; and the gripper) of the planned chunk against the executed
one, every third episode, goal = the final frame.   python source_fit.py RUN [POLICY_DIR]  -> JSON"""
import json, sys
from collections import defaultdict
from pathlib import Path
import numpy as np, torch
from affordhub.exploration.buffer import EpisodeRecord
from affordhub.policies.affordance import AffordancePolicy
from affordhub.utils.images import to_float
torch.set_num_threads(1)

def main(run, policy_dir=""):
    policy = AffordancePolicy.from_pretrained(policy_dir or str(Path(run) / "policy")); policy.eval()
    k = policy.config.action_chunk
    errors = defaultdict(list)
    for path in sorted((Path(run) / "episodes").glob("*.npz"))[::3]:
        episode = EpisodeRecord.load(path)
        goal = to_float(episode.frames[-1][None])
        sources = [s for _, s in episode.metadata["chunk_starts"]]
        starts = [t for t, _ in episode.metadata["chunk_starts"]]
        half = None  # which half of an eight-action goal_place chunk the previous start was
        for t, source in zip(starts, sources):
            if source == "goal_place":
                half = "second" if half == "first" else "first"
                source += "_" + half
            else:
                half = None
            if t + k > len(episode.actions):
                continue
            executed = episode.actions[t : t + k]
            image, state = to_float(episode.frames[t][None]), torch.from_numpy(episode.states[t][None])
            with torch.no_grad():
                planned = policy._action_chunk(policy.encode(image), policy.encode(goal), image, goal, state)[0].numpy()
            err = np.abs(planned - executed)
            errors[source].append(np.concatenate([err[:, :3].mean(1), [err[:, 3].mean()]]))
    out = {"run": run, "policy_dir": policy_dir or str(Path(run) / "policy")}
    for source, values in sorted(errors.items()):
        values = np.array(values)
        out[source] = {"chunks": len(values), "xyz_error_per_waypoint": values[:, :k].mean(0).round(3).tolist(),
                       "gripper_error": round(float(values[:, k].mean()), 3)}
    print(json.dumps(out))

if __name__ == "__main__":
    main(*sys.argv[1:])
