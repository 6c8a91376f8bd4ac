import torch, numpy as np
from affordhub.data import PairGap
from affordhub.data.pairs import FramePairDataset
import torch.nn.functional as F
for gapname, gap in [("start", PairGap.start(0.5)), ("last", PairGap.last())]:
    ds = FramePairDataset(["/work/gq/data/sim400"], gap=gap, image_size=64, split="all")
    g = np.random.default_rng(0)
    idx = g.choice(len(ds), 300, replace=False)
    scores = []
    for i in idx:
        it = ds[int(i)]
        d = (it["observation.goal_image"] - it["observation.image"]).abs().mean(0, keepdim=True)[None]
        scores.append(F.adaptive_avg_pool2d(d, (8, 8)).flatten().numpy())
    s = np.sort(np.array(scores), axis=1)[:, ::-1]
    print(gapname, len(ds), "top-k cell change quantiles (25/50/75%):")
    for k in range(6):
        print("  rank", k, np.round(np.quantile(s[:, k], [0.25, 0.5, 0.75]), 3))
    for th in (0.02, 0.03, 0.05, 0.08):
        print("  threshold", th, "cells above: mean", (s >= th).sum(1).mean().round(2), "quantiles", np.quantile((s >= th).sum(1), [0.1, 0.5, 0.9]))
