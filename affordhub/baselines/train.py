"""Training of the CVAE / Pix2Pix goal models on (current, goal) frame pairs (`affordhub train cvae|pix2pix`).

The pairs are the affordance prior's in its recipes (`affordhub.training.RECIPES`): each episode's first frame as
o_c and its last frame as o_g (`pairs="first-last"`, `PairGap.first_last()`), mirrored left-right half of the
time, so every pair shows an interaction's result; `pairs="last"` takes any frame of an episode as o_c instead,
whose late frames already show the result (pairs that teach a model to copy its input). `config_overrides` sets
fields of the model's config (`CVAEConfig`, `Pix2PixConfig`; `affordhub train cvae|pix2pix --set FIELD=VALUE`).
Run folder:
    model/         the goal model (config.json + model.safetensors + README.md); load_goal_sampler(RUN/model)
    metrics.jsonl  training losses every `log_every` steps
    preview.png    a few held-out scenes, each followed by 4 sampled goals
    summary.json   steps, seconds, final losses
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path

import torch
import torch.nn.functional as F

from affordhub.utils.files import fresh_staging_folder, publish_folder

GOAL_MODELS = ("cvae", "pix2pix")
PAIRS = {"first-last": "(the episode's first frame, its last frame)", "last": "(any frame, the episode's last frame)"}
DEFAULT_PAIRS = "first-last"
CARD = """---
library_name: affordhub
tags: [affordhub, goal-model, {kind}, robotics]
---

# {title} goal model (affordhub baseline)

The {title} baseline of *Visual Affordance Prediction for Guiding Robot Exploration* (Bharadhwaj et al.,
ICRA 2023): given an image of a scene, it generates images of the scene after an interaction. {what}

```python
from affordhub.goals import load_goal_sampler
sampler = load_goal_sampler("THIS_FOLDER_OR_REPO")
goals = sampler.sample_goals(images, num_samples=8)   # (B, 3, {size}, {size}) in [0, 1] -> (B, 8, 3, {size}, {size})
```

## Training

| | |
|---|---|
| pairs | {pairs} |
| datasets | {datasets} |
| steps | {steps} (batch {batch_size}, lr {lr}, seed {seed}) |
| config | {config} |
| final losses | {losses} |
"""
WHAT = {
    "cvae": "A conditional VAE: z is drawn from the learned prior p(z | o_c); see affordhub/baselines/cvae.py.",
    "pix2pix": "A U-Net generator trained against a PatchGAN; dropout (kept on when sampling) is its only noise; "
    "see affordhub/baselines/pix2pix.py.",
}


def config_class(kind: str) -> type:
    """The config dataclass of the goal model `kind` (ValueError naming the known kinds otherwise)."""
    from affordhub.baselines.cvae import CVAEConfig
    from affordhub.baselines.pix2pix import Pix2PixConfig

    classes = {"cvae": CVAEConfig, "pix2pix": Pix2PixConfig}
    if kind not in classes:
        raise ValueError(f"unknown goal model {kind!r}; choose one of {', '.join(GOAL_MODELS)}")
    return classes[kind]


def _build(kind: str, image_size: int, overrides: dict | None = None):
    """The goal model (and Pix2Pix's discriminator) of `kind` at `image_size`, its config with `overrides`."""
    from affordhub.baselines.cvae import CVAEGoalModel
    from affordhub.baselines.pix2pix import Pix2PixGoalModel, patch_discriminator

    overrides = dict(overrides or {})
    for fixed in ("type", "image_size"):
        if fixed in overrides:
            raise ValueError(f"{fixed} is not a setting to override (use --image-size for the size)")
    settings = {"image_size": image_size}
    if kind == "cvae":
        channels = {64: (32, 64, 128, 256), 32: (32, 64, 128), 128: (32, 64, 128, 256, 256)}.get(image_size)
        if channels is None:
            raise ValueError(f"cvae: image_size {image_size} not supported (32, 64 or 128)")
        settings["channels"] = channels
    config = config_class(kind)(**{**settings, **overrides})
    if kind == "cvae":
        return CVAEGoalModel(config), None
    return Pix2PixGoalModel(config), patch_discriminator(config.ndf, config.n_layers_d)


def train_goal_model(
    kind: str,
    datasets: Sequence[str | Path],
    out_dir: str | Path,
    steps: int,
    batch_size: int = 32,
    lr: float | None = None,
    seed: int = 0,
    image_size: int = 64,
    progress: bool = True,
    log_every: int = 25,
    weights: Sequence[float] | None = None,
    hflip: bool = True,
    pairs: str = DEFAULT_PAIRS,
    config_overrides: dict | None = None,
) -> Path:
    """Train a CVAE or Pix2Pix goal model; returns the model folder (RUN/model). An existing RUN/model is reused."""
    from tqdm import tqdm

    from affordhub.data import FramePairDataset, PairGap

    out_dir = Path(out_dir)
    model_dir = out_dir / "model"
    if (model_dir / "config.json").is_file():
        return model_dir
    if steps < 1 or batch_size < 1:
        raise ValueError(f"--steps ({steps}) and --batch-size ({batch_size}) must be >= 1")
    if pairs not in PAIRS:
        raise ValueError(f"unknown pairs {pairs!r}; choose one of {', '.join(PAIRS)}")
    gap = PairGap.first_last() if pairs == "first-last" else PairGap.last()
    torch.manual_seed(seed)
    model, discriminator = _build(kind, image_size, config_overrides)
    lr = lr or model.config.lr
    training_pairs = FramePairDataset(
        [str(d) for d in datasets],
        gap=gap,
        weights=weights,
        split="train",
        seed=seed,
        image_size=image_size,
        hflip=hflip,
    )
    holdout = FramePairDataset([str(d) for d in datasets], gap=gap, split="holdout", seed=seed, image_size=image_size)
    generator = torch.Generator().manual_seed(seed)
    loader = torch.utils.data.DataLoader(
        training_pairs, batch_size=batch_size, sampler=training_pairs.make_sampler(steps * batch_size, generator)
    )
    betas = (0.5, 0.999) if kind == "pix2pix" else (0.9, 0.999)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr, betas=betas)
    d_optimizer = (
        torch.optim.Adam(discriminator.parameters(), lr=lr, betas=betas) if discriminator is not None else None
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    logs: dict = {}
    model.train()
    with (
        (out_dir / "metrics.jsonl").open("w") as log,
        tqdm(total=steps, desc=f"train {kind}", unit="step", disable=not progress, dynamic_ncols=True) as bar,
    ):
        for step, batch in enumerate(loader):
            current, goal = batch["observation.image"], batch["observation.goal_image"]
            if kind == "cvae":
                loss, logs = model.loss(current, goal, step)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
                optimizer.step()
            else:
                logs = _pix2pix_step(model, discriminator, optimizer, d_optimizer, current, goal)
            bar.update(1)
            bar.set_postfix({k: f"{v:.3g}" for k, v in logs.items()}, refresh=False)
            if (step + 1) % log_every == 0 or step + 1 == steps:
                log.write(json.dumps({"step": step + 1, **logs}) + "\n")
    model.eval()
    elapsed = time.perf_counter() - started
    _write_preview(model, holdout if len(holdout) else training_pairs, out_dir / "preview.png", seed)
    tmp = fresh_staging_folder(model_dir)
    model.save_pretrained(tmp)
    titles = {"cvae": "CVAE", "pix2pix": "Pix2Pix"}
    (tmp / "README.md").write_text(
        CARD.format(
            kind=kind,
            title=titles[kind],
            what=WHAT[kind],
            size=image_size,
            pairs=PAIRS[pairs] + (", left-right mirrored with probability 1/2" if hflip else ""),
            config=", ".join(f"{k} {v}" for k, v in dataclasses.asdict(model.config).items() if k != "type"),
            datasets=", ".join(f"`{d}`" for d in datasets),
            steps=steps,
            batch_size=batch_size,
            lr=lr,
            seed=seed,
            losses=", ".join(f"{k} {v:.4g}" for k, v in logs.items()),
        )
    )
    publish_folder(tmp, model_dir)
    (out_dir / "summary.json").write_text(
        json.dumps(
            {
                "kind": kind,
                "steps": steps,
                "batch_size": batch_size,
                "pairs": pairs,
                "elapsed_s": round(elapsed, 1),
                "final": logs,
                "model_dir": str(model_dir),
            },
            indent=2,
        )
    )
    return model_dir


def _pix2pix_step(model, discriminator, optimizer, d_optimizer, current, goal) -> dict:
    """One pix2pix update: D on real vs fake pairs (x 0.5), then G with GAN + lambda_L1 * L1."""
    fake = model(current)
    d_optimizer.zero_grad(set_to_none=True)
    real_logits = discriminator(torch.cat([current, goal], 1) * 2 - 1)
    fake_logits = discriminator(torch.cat([current, fake.detach()], 1) * 2 - 1)
    d_loss = 0.5 * (
        F.binary_cross_entropy_with_logits(real_logits, torch.ones_like(real_logits))
        + F.binary_cross_entropy_with_logits(fake_logits, torch.zeros_like(fake_logits))
    )
    d_loss.backward()
    d_optimizer.step()
    optimizer.zero_grad(set_to_none=True)
    fooled = discriminator(torch.cat([current, fake], 1) * 2 - 1)
    gan = F.binary_cross_entropy_with_logits(fooled, torch.ones_like(fooled))
    l1 = F.l1_loss(fake, goal)
    (gan + model.config.lambda_l1 * l1).backward()
    optimizer.step()
    return {"d_loss": d_loss.item(), "g_gan": gan.item(), "g_l1": l1.item()}


def _write_preview(model, dataset, path: Path, seed: int, scenes: int = 4, samples: int = 4) -> None:
    from affordhub.utils.images import save_image_grid

    count = min(scenes, len(dataset))
    images = torch.stack([dataset[i]["observation.image"] for i in range(count)])
    goals = model.sample_goals(images, num_samples=samples, generator=torch.Generator().manual_seed(seed))
    save_image_grid(torch.cat([images[:, None], goals], 1), path)
