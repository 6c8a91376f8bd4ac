"""Session 8 experiment: complete a sampled move plan to whole objects in code space before moving.

The named cells grow to the 8-connected set of cells whose code is not the table's (the current image's most
frequent code). Rows: the prior's goals as sampled, and with completion.   python whole_objects.py PRIOR OUT
"""

import sys

import numpy as np
import torch
import torch.nn.functional as F

import affordhub.policies.affordance.prior as prior_module
from affordhub.metrics import SamplingOptions, make_scenes
from affordhub.metrics.evaluate import evaluate_goals, sample_scene_goals
from affordhub.policies.affordance.modeling_affordance import AffordancePolicy

torch.set_num_threads(1)
original = prior_module.apply_move


def object_mask(current, plan, grid):
    h, w = grid
    table = current.mode(dim=1).values
    objecty = (current != table[:, None]).view(-1, 1, h, w).float()
    named = plan < h * w
    mask = torch.zeros(len(current), h * w)
    mask.scatter_(1, plan.clamp(max=h * w - 1), named.float())
    mask = mask.view(-1, 1, h, w)
    for _ in range(h * w):
        grown = torch.maximum(mask, F.max_pool2d(mask, 3, 1, 1) * objecty)
        if torch.equal(grown, mask):
            break
        mask = grown
    return mask.view(-1, h * w) > 0


def completed_move(current, plan, offset, grid, radius):
    h, w = grid
    mask = object_mask(current, plan, grid)
    cells = [torch.nonzero(row).flatten() for row in mask]
    p = max(1, max(len(c) for c in cells))
    full = torch.full((len(current), p), h * w, dtype=torch.long)
    for i, c in enumerate(cells):
        full[i, : len(c)] = c
    return original(current, full, offset, grid, radius)


def main(path, out):
    policy = AffordancePolicy.from_pretrained(path).eval()
    scenes = make_scenes(24, seed=1000)
    for name, fn in (("as sampled", original), ("plan completed to whole objects", completed_move)):
        prior_module.apply_move = fn
        row, _ = evaluate_goals(scenes, sample_scene_goals(policy, scenes, SamplingOptions()))
        print(name, {k: round(v, 3) for k, v in row.items() if isinstance(v, float)})


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
