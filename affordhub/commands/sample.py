"""`affordhub sample`: imagine goal images for a scene with a trained goal model.

    affordhub sample --model RUN2/policy --image scene.png --num 8 --seed 0 --out goals.png [--individual DIR]

`--model` is any goal sampler `affordhub.goals.load_goal_sampler` loads: the affordance policy, or the CVAE /
Pix2Pix baselines (`affordhub train cvae|pix2pix`). The grid shows the input first, then the goals. A
non-square image is centre-cropped to a square, then resized to the model's input size: the framing the dataset
builders give the training frames. `--top-k` / `--top-p` apply to the affordance policy only.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers) -> None:
    """Add `affordhub sample`."""
    parser = subparsers.add_parser(
        "sample",
        help="sample goal images for a scene",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--model",
        required=True,
        help="goal model folder or Hub repo id (affordance policy, cvae, pix2pix; HF cache used offline)",
    )
    parser.add_argument(
        "--image",
        required=True,
        help="scene image (PNG/JPEG); centre-cropped to a square and resized to the model's size",
    )
    parser.add_argument("--num", type=int, default=8, help="number of goals (default: 8)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--temperature", type=float, default=1.0)
    parser.add_argument("--top-k", type=int)
    parser.add_argument("--top-p", type=float)
    parser.add_argument("--revision", help="Hub revision (branch, tag or commit)")
    parser.add_argument("--out", required=True, help="output grid PNG")
    parser.add_argument("--individual", metavar="DIR", help="also write each goal as DIR/goal_NN.png")
    parser.set_defaults(func=run, user_errors=(ValueError, RuntimeError, OSError))


def _load_image(path: Path, size: int):
    """The scene as the model's input: (1, 3, size, size) in [0, 1], centre-cropped and resized like the builders."""
    from PIL import Image, UnidentifiedImageError

    from affordhub.utils.images import center_crop_resize, to_float
    from dataset_builders.image import image_to_rgb

    try:
        with Image.open(path) as image:
            rgb = image_to_rgb(image)  # 16-bit greyscale is scaled to 8 bits, not saturated
    except (FileNotFoundError, UnidentifiedImageError, OSError, Image.DecompressionBombError) as e:
        raise ValueError(f"{path}: cannot read the image ({e})") from e
    return to_float(center_crop_resize(rgb, size))[None]


def run(args: argparse.Namespace) -> int:
    """Sample the goals and write the grid; returns the exit code."""
    import time

    import torch

    from affordhub.goals import load_goal_sampler
    from affordhub.policies.affordance import AffordancePolicy
    from affordhub.utils.images import save_image_grid, to_uint8

    if args.num < 1:
        raise ValueError(f"--num must be >= 1, got {args.num}")
    sampler = load_goal_sampler(args.model, revision=args.revision)
    truncation = {"top_k": args.top_k, "top_p": args.top_p}
    if not isinstance(sampler, AffordancePolicy):
        if any(value is not None for value in truncation.values()):
            raise ValueError(f"--top-k/--top-p apply to the affordance policy only; {args.model} is not one")
        truncation = {}
    image = _load_image(Path(args.image), sampler.image_size)
    started = time.perf_counter()
    generator = torch.Generator(next(sampler.parameters()).device).manual_seed(args.seed)
    goals = sampler.sample_goals(
        image, num_samples=args.num, temperature=args.temperature, generator=generator, **truncation
    )
    elapsed = time.perf_counter() - started
    grid = torch.cat([image.cpu(), goals[0].cpu()])[None]
    save_image_grid(grid, args.out)
    if args.individual:
        from PIL import Image

        folder = Path(args.individual)
        folder.mkdir(parents=True, exist_ok=True)
        for i, goal in enumerate(goals[0]):
            Image.fromarray(to_uint8(goal)).save(folder / f"goal_{i:02d}.png")
    print(
        f"sampled {args.num} goals in {elapsed:.1f} s -> {args.out}"
        + (f" and {args.individual}/goal_*.png" if args.individual else "")
    )
    return 0
