"""Session 8 feasibility: what the move representation can show, before any prior is trained.

Rows on the goal ablation's 24 held-out scenes: (1) the real goal's move, read from its pixels by `move_plan` and
applied to the input's VQ codes (the representation's ceiling), (2) 8 random moves per scene: the cells of a random
object of the input (a connected set of pixels that differ from the table) by a uniformly random whole-cell offset
(off-grid cells dropped). Both grow the named cells to whole objects in code space (`object_cells`), as sampling does.
SCENES / SCENE_SEED (environment, default 24 / 1000) pick the scene set.    python move_ceiling.py VQ_DIR OUT.json
"""

import json
import os
import sys

import cv2
import numpy as np
import torch

from affordhub.metrics import make_scenes
from affordhub.metrics.evaluate import _to_model_input, _to_scene_images, evaluate_goals
from affordhub.policies.affordance.modeling_affordance import AffordancePolicy
from affordhub.policies.affordance.prior import OBJECT_COLOR_DISTANCE, apply_move, move_offsets, move_plan, object_cells

torch.set_num_threads(1)
R, P = 4, 6


def random_moves(image, codes, rng, n=8):
    c = image.astype(np.float32) / 255
    obj = np.abs(c - np.median(c.reshape(-1, 3), 0)).max(-1) > OBJECT_COLOR_DISTANCE
    count, labels = cv2.connectedComponents(obj.astype(np.uint8), connectivity=8)
    sizes = np.bincount(labels.ravel())
    comps = [i for i in range(1, count) if sizes[i] >= 6 and labels[-8:].ravel().tolist().count(i) == 0]
    plans, offsets = [], []
    for _ in range(n):
        fp = labels == comps[rng.integers(len(comps))]
        ys, xs = np.nonzero(fp)
        cov = np.bincount((ys // 8) * 8 + xs // 8, minlength=64)
        named = [int(i) for i in np.argsort(-cov, kind="stable") if cov[i] > 0][:P]
        plans.append(named + [64] * (P - len(named)))
        offsets.append(int(rng.integers((2 * R + 1) ** 2)))
    return torch.tensor(plans), torch.tensor(offsets)


def main(vq_dir, out):
    policy = AffordancePolicy.from_pretrained(vq_dir).eval()
    scenes = make_scenes(int(os.environ.get("SCENES", 24)), seed=int(os.environ.get("SCENE_SEED", 1000)))
    rng = np.random.default_rng(0)
    oracle, rand, recon = [], [], []
    for s in scenes:
        img = _to_model_input(s.image[None], 64)
        goal_img = _to_model_input(s.real_goal[None], 64)
        with torch.no_grad():
            codes = policy.encode(img).flatten(1)
            tokens = move_plan(img, goal_img, (8, 8), P, R)
            g = apply_move(codes, object_cells(codes, tokens[:, :P], (8, 8)), tokens[:, P], (8, 8), R)
            oracle.append(_to_scene_images(policy.decode(g.view(1, 8, 8)), 64))
            plans, offs = random_moves(s.image, codes, rng)
            g = apply_move(codes.repeat(8, 1), object_cells(codes.repeat(8, 1), plans, (8, 8)), offs, (8, 8), R)
            rand.append(_to_scene_images(policy.decode(g.view(8, 8, 8)), 64))
            recon.append(_to_scene_images(policy.decode(codes.view(1, 8, 8)), 64))
        print(s.index, tokens.tolist(), move_offsets(R)[tokens[0, P]].tolist())
    result = {}
    for name, goals in (("VQ round trip", recon), ("real goal's move on the codes", oracle), ("random moves", rand)):
        row, _ = evaluate_goals(scenes, np.stack(goals))
        result[name] = row
        print(name, {k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()})
    json.dump(result, open(out, "w"), indent=1)
    from affordhub.metrics.evaluate import save_goal_grid
    save_goal_grid(out.replace(".json", "_random.png"), scenes[:6], np.stack(rand)[:6])
    save_goal_grid(out.replace(".json", "_oracle.png"), scenes[:6], np.stack(oracle)[:6])


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
