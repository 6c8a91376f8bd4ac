"""Code flicker of VQ-VAEs: of the cells whose pixels did not change between two frames, the share whose code did.

    python benchmarks/code_flicker.py --dataset data/sim --model runs/vqvae/policy [runs/other/policy ...]

Pairs: the (first frame, last frame) of each held-out episode (`PairGap.first_last()`, the training split's
complement), so the two frames show the scene before and after an interaction with the arm out of view and most
cells are pixel-identical. Prints one line per model: the flicker, the share of unchanged cells, the PSNR.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")


def main(argv: list[str] | None = None) -> int:
    """Measure every --model on the same held-out pairs."""
    import torch

    from affordhub.data import FramePairDataset, PairGap
    from affordhub.keys import OBS_GOAL_IMAGE, OBS_IMAGE
    from affordhub.policies.affordance import AffordancePolicy
    from affordhub.training.metrics import code_flicker

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", nargs="+", required=True, help="LeRobot dataset folder(s)")
    parser.add_argument("--model", nargs="+", required=True, help="policy folders with a trained VQ-VAE")
    parser.add_argument("--holdout-fraction", type=float, default=0.1)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    pairs = FramePairDataset(
        args.dataset, gap=PairGap.first_last(), split="holdout", holdout_fraction=args.holdout_fraction
    )
    current = torch.stack([pairs[i][OBS_IMAGE] for i in range(len(pairs))])
    goal = torch.stack([pairs[i][OBS_GOAL_IMAGE] for i in range(len(pairs))])
    print(f"{len(pairs)} held-out (first frame, last frame) pairs of {', '.join(args.dataset)}")
    for model in args.model:
        policy = AffordancePolicy.from_pretrained(model).eval()
        with torch.no_grad():
            flickered, unchanged = code_flicker(current, goal, policy.encode(current), policy.encode(goal))
            mse = ((policy.decode(policy.encode(current)) - current) ** 2).mean()
        cells = current.shape[0] * policy.config.num_codes
        print(
            f"{model}: code flicker {flickered / max(unchanged, 1):.3f} ({flickered} of {unchanged} unchanged cells; "
            f"{unchanged / cells:.0%} of all cells unchanged), reconstruction PSNR {-10 * torch.log10(mse).item():.1f} dB"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
