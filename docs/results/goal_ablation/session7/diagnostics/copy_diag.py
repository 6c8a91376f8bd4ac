"""How often is a changed goal cell's code present elsewhere in the current image's codes? (pointer-copy signal)"""
import sys, numpy as np, torch
torch.set_num_threads(1)
from affordhub.policies.affordance import AffordancePolicy
from affordhub.sim.simdata import simulate_episode, object_pool, UnstableEpisodeError
from affordhub.utils.images import to_float
pol = AffordancePolicy.from_pretrained(sys.argv[1]); pol.eval()
pool = object_pool(None, exclude_eval_objects=True)
n = int(sys.argv[2]) if len(sys.argv) > 2 else 120
stats = dict(changed=0, to_bg=0, to_obj=0, obj_in_current=0, obj_same_cell=0, obj_nearby=0)
for idx in range(n):
    try:
        ep = simulate_episode(77, idx, pool=pool)
    except UnstableEpisodeError:
        continue
    with torch.no_grad():
        c = pol.encode(to_float(np.stack([ep.frames[0], ep.frames[-1]]))).numpy().reshape(2, -1)
    cur, goal = c
    vals, counts = np.unique(cur, return_counts=True)
    bg = set(vals[counts >= 8])  # codes covering many cells: table
    for i in np.nonzero(cur != goal)[0]:
        stats["changed"] += 1
        t = goal[i]
        if t in bg:
            stats["to_bg"] += 1
            continue
        stats["to_obj"] += 1
        if t in set(cur):
            stats["obj_in_current"] += 1
print(n, stats)
