"""Pix2Pix goal model (Isola et al. 2017): a U-Net generator o_c -> o_g trained against a PatchGAN.

Following `junyanz/pytorch-CycleGAN-and-pix2pix` (`models/networks.py`, `models/pix2pix_model.py`):
- generator `UnetGenerator(3, 3, num_downs=log2(image_size), ngf)`: nested skip blocks, 4x4 stride-2 convs,
  BatchNorm, LeakyReLU 0.2 down / ReLU up, dropout 0.5, tanh output. The original puts dropout in the `ngf*8`
  middle blocks, which `unet_256` has 3 of and a 64 px U-Net only 1 of (at 2x2): `dropout_blocks` (default 3)
  puts it in the 3 innermost non-innermost blocks at any size (at 64 px: 2x2, 4x4 and 8x8), so the noise
  reaches the scales where objects are;
- discriminator `NLayerDiscriminator(6, ndf, n_layers=3)` on cat(o_c, o_g): the "70x70 PatchGAN" (at 64x64 a
  6x6 map of patch logits whose fields cover the whole image);
- losses: vanilla GAN (BCE with logits), generator + lambda_L1 (100) * L1, discriminator loss x 0.5;
  Adam 2e-4, beta1 0.5; no image pool.
There is no latent z: as in pix2pix, dropout is the only noise, and it stays on when sampling (BatchNorm uses its
running statistics), seeded from the `generator`. `temperature` has no meaning here and is ignored. The saved
goal model is the generator; the discriminator is only used for training.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from affordhub.baselines.common import GoalModelHubMixin, check_images, num_halvings, seeded_global_rng
from affordhub.utils.bounds import check_float_fields, check_int_fields, check_sampling_arguments
from affordhub.utils.generators import per_image_generators

# Accepted ranges of the config fields that size memory or work (closed intervals).
PIX2PIX_INT_RANGES = {
    "image_size": (32, 1024),
    "ngf": (1, 1024),
    "ndf": (1, 1024),
    "n_layers_d": (1, 8),
    "dropout_blocks": (0, 16),
}
PIX2PIX_FLOAT_RANGES = {"lambda_l1": (0.0, 1e4), "dropout": (0.0, 1.0), "lr": (0.0, 10.0)}


@dataclass
class Pix2PixConfig:
    """Hyper-parameters of the Pix2Pix goal model (its config.json).

    Beyond pix2pix's defaults: `dropout_blocks` (3, the number of dropout blocks of `unet_256`, at any image
    size). `lambda_l1` stays pix2pix's 100: in docs/results/baselines_sweep, 10 and 1 change more goals (19 %
    against 4 %) but invent an object in 65-81 % of them, and their valid changes stay at 1-3 %.
    """

    type: str = "pix2pix"
    image_size: int = 64
    ngf: int = 32
    ndf: int = 32
    n_layers_d: int = 3
    lambda_l1: float = 100.0
    dropout: float = 0.5
    dropout_blocks: int = 3  # U-Net blocks (innermost first, the bottleneck excluded) whose up path has dropout
    lr: float = 2e-4

    def __post_init__(self) -> None:
        """Refuse sizes and weights outside what a model can be built and trained from (config.json is input)."""
        check_int_fields(self, PIX2PIX_INT_RANGES)
        check_float_fields(self, PIX2PIX_FLOAT_RANGES)


class UnetSkipBlock(nn.Module):
    """One level of the U-Net: down, the inner block, up, concatenated with the input (pix2pix's skip block)."""

    def __init__(
        self,
        outer: int,
        inner: int,
        input_channels: int | None = None,
        submodule: nn.Module | None = None,
        outermost: bool = False,
        innermost: bool = False,
        dropout: float = 0.0,
    ):
        super().__init__()
        self.outermost = outermost
        input_channels = input_channels or outer
        down = nn.Conv2d(input_channels, inner, 4, 2, 1, bias=False)
        if outermost:
            layers = [down, submodule, nn.ReLU(True), nn.ConvTranspose2d(inner * 2, outer, 4, 2, 1), nn.Tanh()]
        elif innermost:
            layers = [
                nn.LeakyReLU(0.2, True),
                down,
                nn.ReLU(True),
                nn.ConvTranspose2d(inner, outer, 4, 2, 1, bias=False),
                nn.BatchNorm2d(outer),
            ]
        else:
            layers = [
                nn.LeakyReLU(0.2, True),
                down,
                nn.BatchNorm2d(inner),
                submodule,
                nn.ReLU(True),
                nn.ConvTranspose2d(inner * 2, outer, 4, 2, 1, bias=False),
                nn.BatchNorm2d(outer),
            ]
            if dropout:
                layers.append(nn.Dropout(dropout))
        self.model = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.model(x) if self.outermost else torch.cat([x, self.model(x)], 1)


def unet_generator(num_downs: int, ngf: int, dropout: float, dropout_blocks: int = 3) -> nn.Module:
    """pix2pix's `UnetGenerator(3, 3, num_downs, ngf, use_dropout=True)`, dropout in `dropout_blocks` blocks.

    Blocks are counted from the innermost one outwards (the innermost itself has none, as in pix2pix); with
    `dropout_blocks` 0 the generator is deterministic and every sample of an image is the same.
    """
    block = UnetSkipBlock(ngf * 8, ngf * 8, innermost=True)
    widths = [(ngf * 8, ngf * 8)] * (num_downs - 5) + [(ngf * 4, ngf * 8), (ngf * 2, ngf * 4), (ngf, ngf * 2)]
    for index, (outer, inner) in enumerate(widths):
        block = UnetSkipBlock(outer, inner, submodule=block, dropout=dropout if index < dropout_blocks else 0.0)
    return UnetSkipBlock(3, ngf, input_channels=3, submodule=block, outermost=True)


def patch_discriminator(ndf: int, n_layers: int) -> nn.Module:
    """pix2pix's `NLayerDiscriminator(6, ndf, n_layers)` with BatchNorm."""
    layers: list[nn.Module] = [nn.Conv2d(6, ndf, 4, 2, 1), nn.LeakyReLU(0.2, True)]
    multiplier = 1
    for n in range(1, n_layers):
        previous, multiplier = multiplier, min(2**n, 8)
        layers += [
            nn.Conv2d(ndf * previous, ndf * multiplier, 4, 2, 1, bias=False),
            nn.BatchNorm2d(ndf * multiplier),
            nn.LeakyReLU(0.2, True),
        ]
    previous, multiplier = multiplier, min(2**n_layers, 8)
    layers += [
        nn.Conv2d(ndf * previous, ndf * multiplier, 4, 1, 1, bias=False),
        nn.BatchNorm2d(ndf * multiplier),
        nn.LeakyReLU(0.2, True),
        nn.Conv2d(ndf * multiplier, 1, 4, 1, 1),
    ]
    return nn.Sequential(*layers)


class Pix2PixGoalModel(
    nn.Module, GoalModelHubMixin, library_name="affordhub", tags=["affordhub", "goal-model", "pix2pix"]
):
    """The U-Net generator; `sample_goals` implements `affordhub.goals.GoalSampler` (dropout noise)."""

    def __init__(self, config: Pix2PixConfig | None = None):
        super().__init__()
        config = config or Pix2PixConfig()
        if isinstance(config, dict):
            config = Pix2PixConfig(**config)
        num_downs = num_halvings(config.image_size, 1)
        if num_downs < 5:
            raise ValueError(f"pix2pix: image_size must be at least 32, got {config.image_size}")
        self.config = config
        self.generator = unet_generator(num_downs, config.ngf, config.dropout, config.dropout_blocks)

    @property
    def image_size(self) -> int:
        return self.config.image_size

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """[0, 1] images -> generated goals in [0, 1]."""
        return (self.generator(images * 2 - 1) + 1) / 2

    @torch.no_grad()
    def sample_goals(
        self,
        images: torch.Tensor,
        num_samples: int = 8,
        temperature: float = 1.0,
        generator: torch.Generator | Sequence[torch.Generator] | None = None,
    ) -> torch.Tensor:
        """(B, 3, S, S) in [0, 1] -> (B, num_samples, 3, S, S); each sample draws its own dropout masks.

        `generator`: one for the batch, or B, one per image: image i's masks then come from generator i only (the
        masks are drawn by torch's dropout from the global RNG, so each image runs through the network on its own).
        """
        images = check_images(images, self.image_size).to(next(self.parameters()).device)
        check_sampling_arguments(num_samples, temperature)
        per_image = per_image_generators(generator, len(images))
        was_training = self.training
        self.eval()
        for module in self.modules():
            if isinstance(module, nn.Dropout):
                module.train()  # pix2pix's noise source stays on at test time
        try:
            if per_image is None:
                with seeded_global_rng(generator):
                    goals = self(images.repeat_interleave(num_samples, 0))
            else:
                goals = torch.cat([self._dropout_samples(image, num_samples, g) for image, g in zip(images, per_image)])
        finally:
            self.train(was_training)
        return goals.view(len(images), num_samples, *goals.shape[1:])

    def _dropout_samples(self, image: torch.Tensor, num_samples: int, generator: torch.Generator) -> torch.Tensor:
        """`num_samples` goals (N, 3, S, S) for one image (3, S, S), dropout seeded from `generator`."""
        with seeded_global_rng(generator):
            return self(image[None].expand(num_samples, -1, -1, -1))
