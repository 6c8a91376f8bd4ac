"""Diagnostic (session 8): do a prior's own token log-probabilities tell its bad goals from its good ones?

For each of the goal-ablation's held-out scenes, draw N goals (temperature 1, the plan first when the prior has
one), record per goal: log p(plan), log p(goal codes | plan) summed, the lowest goal-token log p, the number of
goal cells that differ from the current codes; then read every goal back (affordhub.metrics) and compare
selection rules that keep 8 of the N by a likelihood score against the first 8 drawn.

    python rerank.py PRIOR_DIR OUT.json [N] [keeps_rest]
"""

import json
import sys
import time

import numpy as np
import torch

from affordhub.metrics import make_scenes
from affordhub.metrics.evaluate import _to_model_input, _to_scene_images, evaluate_goals
from affordhub.policies.affordance.modeling_affordance import AffordancePolicy
from affordhub.policies.affordance.prior import KVCache

torch.set_num_threads(1)


def sample_with_logprobs(prior, current, num_samples, generator, keeps_rest):
    """prior.sample's loop at temperature 1, also returning per-token log-probs of what was drawn."""
    n, p = prior.config.num_codes, prior.config.plan_cells
    prompt = current.repeat_interleave(num_samples, dim=0)
    cache = KVCache(prior.config, prompt.shape[0], prior.sequence_length - 1, prompt.device, torch.float32)
    logits = prior(prompt, cache)[:, -1]
    plan = torch.empty(prompt.shape[0], p, dtype=torch.long)
    plan_lp = torch.zeros(prompt.shape[0])
    for slot in range(p):
        lp = prior._plan_constraints(logits, plan[:, :slot]).float().log_softmax(-1)
        plan[:, slot] = torch.multinomial(lp.exp(), 1, generator=generator).squeeze(1)
        plan_lp += lp.gather(1, plan[:, slot : slot + 1]).squeeze(1).nan_to_num(0.0)
        logits = prior(plan[:, slot : slot + 1], cache)[:, -1]
    keep = None
    if p and keeps_rest:
        keep = ~(plan[:, :, None] == torch.arange(n)).any(1)
    goal = torch.empty(prompt.shape[0], n, dtype=torch.long)
    token_lp = torch.zeros(prompt.shape[0], n)
    for i in range(n):
        lp = logits.float().log_softmax(-1)
        goal[:, i] = torch.multinomial(lp.exp(), 1, generator=generator).squeeze(1)
        if keep is not None:
            goal[:, i] = torch.where(keep[:, i], prompt[:, i], goal[:, i])
        token_lp[:, i] = lp.gather(1, goal[:, i : i + 1]).squeeze(1)
        if i + 1 < n:
            logits = prior(goal[:, i : i + 1], cache)[:, -1]
    changed = goal != prompt
    return goal, plan_lp, token_lp, changed


def main(prior_dir, out, num_samples=32, keeps_rest=False):
    started = time.time()
    policy = AffordancePolicy.from_pretrained(prior_dir).eval()
    scenes = make_scenes(24, seed=1000)
    goals_img, feats = [], []
    for scene in scenes:
        image = _to_model_input(scene.image[None], 64)
        with torch.no_grad():
            codes = policy.encode(image).flatten(1)
            gen = torch.Generator().manual_seed(scene.index)
            goal, plan_lp, token_lp, changed = sample_with_logprobs(policy.prior, codes, num_samples, gen, keeps_rest)
            h = w = int(goal.shape[1] ** 0.5)
            decoded = policy.decode(goal.view(-1, h, w))
        goals_img.append(_to_scene_images(decoded, 64))
        feats.append({
            "plan_lp": plan_lp.tolist(),
            "goal_lp": token_lp.sum(1).tolist(),
            "min_lp": token_lp.min(1).values.tolist(),
            "changed_cells": changed.sum(1).tolist(),
            "changed_lp": (token_lp * changed).sum(1).tolist(),
        })
    goals_img = np.stack(goals_img)
    _, details = evaluate_goals(scenes, goals_img)
    by_scene = {}
    for d in details:
        by_scene.setdefault(d["scene"], []).append(d)
    rules = {
        "first 8 drawn": lambda f, k: np.arange(8),
        "top 8 by log p(plan) + log p(goal)": lambda f, k: np.argsort(-(np.array(f["plan_lp"]) + np.array(f["goal_lp"])))[:8],
        "top 8 by log p(goal)": lambda f, k: np.argsort(-np.array(f["goal_lp"]))[:8],
        "top 8 by lowest token log p": lambda f, k: np.argsort(-np.array(f["min_lp"]))[:8],
        "top 8 by mean log p of changed cells": lambda f, k: np.argsort(
            -(np.array(f["changed_lp"]) / np.maximum(1, np.array(f["changed_cells"]))))[:8],
        "bottom 8 by lowest token log p": lambda f, k: np.argsort(np.array(f["min_lp"]))[:8],
    }
    table = {}
    for name, rule in rules.items():
        picked = []
        for scene, f in zip(scenes, feats):
            rows = by_scene[scene.index]
            picked += [rows[i] for i in rule(f, 8)]
        objects = sum(r["objects"] for r in picked)
        table[name] = {
            "objects_present": sum(r["present"] for r in picked) / objects,
            "goals_inventing": float(np.mean([r["invented"] > 0 for r in picked])),
            "change_rate": float(np.mean([r["moved"] > 0 or r["stacked"] > 0 for r in picked])),
            "valid_change_rate": float(np.mean([(r["moved"] > 0 or r["stacked"] > 0) and r["present"] == r["objects"] and r["invented"] == 0 for r in picked])),
        }
    result = {"prior": prior_dir, "num_samples": num_samples, "keeps_rest": keeps_rest, "scenes": 24,
              "seconds": round(time.time() - started), "rules": table}
    open(out, "w").write(json.dumps(result, indent=1))
    for name, row in table.items():
        print(f"{name:45s} kept {row['objects_present']:.0%} inv {row['goals_inventing']:.0%} "
              f"chg {row['change_rate']:.0%} valid {row['valid_change_rate']:.0%}")
    print(result["seconds"], "s")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 32,
         len(sys.argv) > 4 and sys.argv[4] == "keeps_rest")
