"""Session 8: what `move_plan` reads from passive (first frame, last frame) pairs: how often it finds a moved
object, how many cells it names, the offsets.    python move_stats.py DATASET_DIR EPISODES OUT.json"""

import glob
import io
import json
import sys
from collections import Counter

import numpy as np
import pyarrow.parquet as pq
import torch
from PIL import Image

from affordhub.policies.affordance.prior import move_offsets, move_plan


def main(root, episodes, out):
    firsts, lasts = [], []
    for path in sorted(glob.glob(f"{root}/data/chunk-*/*.parquet")):
        df = pq.read_table(path, columns=["observation.image", "episode_index", "frame_index"]).to_pandas()
        for _, e in df.groupby("episode_index"):
            e = e.sort_values("frame_index")
            firsts.append(np.array(Image.open(io.BytesIO(e.iloc[0]["observation.image"]["bytes"]))))
            lasts.append(np.array(Image.open(io.BytesIO(e.iloc[-1]["observation.image"]["bytes"]))))
            if len(firsts) >= episodes:
                break
        if len(firsts) >= episodes:
            break
    to = lambda a: torch.tensor(np.stack(a)).permute(0, 3, 1, 2).float() / 255
    tokens = move_plan(to(firsts), to(lasts), (8, 8), 6, 4)
    named = (tokens[:, :6] < 64).sum(1)
    offsets = move_offsets(4)[tokens[:, 6]]
    found = named > 0
    result = {
        "dataset": root, "pairs": len(tokens), "move_found": float(found.float().mean()),
        "cells_named": dict(Counter(named.tolist())),
        "offset_zero_among_found": float((offsets[found].abs().sum(1) == 0).float().mean()),
        "offset_clipped_among_found": float((offsets[found].abs().max(1).values == 4).float().mean()),
        "mean_abs_offset_cells": offsets[found].abs().float().mean(0).tolist(),
    }
    json.dump(result, open(out, "w"), indent=1)
    print(result)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
