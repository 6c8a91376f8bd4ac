"""CVAE goal model (Sohn et al. 2015): p(o_g | o_c) = E_{z ~ p(z | o_c)} p(o_g | o_c, z).

As MODELS.md specifies, with x = the current image o_c and y = the goal o_g:
- posterior q(z | x, y) and prior p(z | x): conv 4x4 stride 2 trunks (32 -> 64 -> 128 -> 256 channels, GroupNorm,
  LeakyReLU) down to 4x4, then FC -> 2 z_dim (mean, log-variance);
- decoder p(y | x, z): FC([z, h_x]) -> 4x4x256, transposed convs 4x4 stride 2 back to the image;
  U-Net skips from x at the coarse levels (`skip_levels`), so the decoder sees the scene's layout.
- loss: per-image summed squared error + beta * KL(q || p), beta warmed up linearly over `kl_warmup_steps`,
  with `free_bits` nats per latent dimension.

Against posterior collapse (a decoder that ignores z returns a blurred copy of x whatever z is), two changes to
the decoder, both on by default and documented in `CVAEConfig`:
- `predict_difference`: the decoder outputs the goal's difference from x (tanh, added to x; clamped to [0, 1]
  when sampling) instead of the goal itself, so the unchanged scene costs nothing and the loss is spent on what
  moves, which only z tells;
- `z_every_scale`: z is broadcast and concatenated to the input of every decoder level, not only to the 4x4
  bottleneck, so it can place a change at the image's own resolution.
Sampling draws z from the learned prior p(z | x) with its standard deviation times `temperature`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from affordhub.baselines.common import GoalModelHubMixin, check_images, num_halvings
from affordhub.utils.bounds import check_float_fields, check_int_fields, check_sampling_arguments
from affordhub.utils.generators import per_image_generators

# Accepted ranges of the config fields that size memory or work (closed intervals).
CVAE_INT_RANGES = {"image_size": (8, 1024), "z_dim": (1, 4096), "skip_levels": (0, 8), "kl_warmup_steps": (0, 10**8)}
CVAE_FLOAT_RANGES = {"beta": (0.0, 1e3), "free_bits": (0.0, 100.0), "lr": (0.0, 10.0)}


@dataclass
class CVAEConfig:
    """Hyper-parameters of the CVAE goal model (saved as its config.json; `type` says what loads it).

    Beyond MODELS.md's CVAE, against posterior collapse: KL annealing (`kl_warmup_steps`), free bits
    (`free_bits`), a decoder of the goal's difference from the current image (`predict_difference`) and z at every
    decoder level (`z_every_scale`); the module docstring says why. `free_bits` 0.05 is the sweep's choice
    (docs/results/baselines_sweep: 0.5 kept fewer objects and moved none either).
    """

    type: str = "cvae"
    image_size: int = 64
    z_dim: int = 32
    channels: tuple[int, ...] = (32, 64, 128, 256)
    skip_levels: int = 2  # decoder levels (coarsest first) that get the current image's features
    beta: float = 1.0
    kl_warmup_steps: int = 500  # beta grows linearly from 0 over these steps (KL annealing)
    free_bits: float = 0.05  # nats per latent dimension the KL term does not charge for
    predict_difference: bool = True  # decode goal - current (added to the current image), not the goal itself
    z_every_scale: bool = True  # concatenate z to every decoder level's input, not only the bottleneck's
    lr: float = 3e-4

    def __post_init__(self) -> None:
        """Refuse sizes and weights outside what a model can be built and trained from (config.json is input)."""
        check_int_fields(self, CVAE_INT_RANGES)
        check_float_fields(self, CVAE_FLOAT_RANGES)
        for name in ("predict_difference", "z_every_scale"):
            if type(getattr(self, name)) is not bool:
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        channels = self.channels
        if (
            not isinstance(channels, list | tuple)
            or not 1 <= len(channels) <= 8
            or any(type(width) is not int or not 8 <= width <= 4096 or width % 8 for width in channels)
        ):
            raise ValueError(f"channels must be 1 to 8 multiples of 8 in [8, 4096], got {channels!r}")


def _trunk(in_channels: int, channels: tuple[int, ...]) -> nn.ModuleList:
    layers, previous = [], in_channels
    for width in channels:
        layers.append(nn.Sequential(nn.Conv2d(previous, width, 4, 2, 1), nn.GroupNorm(8, width), nn.LeakyReLU(0.2)))
        previous = width
    return nn.ModuleList(layers)


class CVAEGoalModel(nn.Module, GoalModelHubMixin, library_name="affordhub", tags=["affordhub", "goal-model", "cvae"]):
    """Conditional VAE over goal images; `sample_goals` implements `affordhub.goals.GoalSampler`."""

    def __init__(self, config: CVAEConfig | None = None):
        super().__init__()
        config = config or CVAEConfig()
        if isinstance(config, dict):
            config = CVAEConfig(**config)
        config.channels = tuple(config.channels)
        if num_halvings(config.image_size, 4) != len(config.channels):
            raise ValueError(
                f"cvae: {len(config.channels)} downsamplings take {config.image_size}px to "
                f"{config.image_size >> len(config.channels)}px, not 4px; give log2(size/4) channels"
            )
        self.config = config
        channels = config.channels
        flat = channels[-1] * 16
        self.context = _trunk(3, channels)  # x -> features for the prior and the decoder's skips
        self.posterior_trunk = _trunk(6, channels)
        self.prior_head = nn.Linear(flat, 2 * config.z_dim)
        self.posterior_head = nn.Linear(flat, 2 * config.z_dim)
        self.context_head = nn.Linear(flat, 256)
        self.decoder_input = nn.Linear(config.z_dim + 256, flat)
        ups, widths = [], list(reversed(channels))
        for level, width in enumerate(widths):
            skip = widths[level] if level < config.skip_levels else 0
            skip += config.z_dim if config.z_every_scale else 0
            out = widths[level + 1] if level + 1 < len(widths) else 32
            last = level == len(widths) - 1
            ups.append(
                nn.Sequential(
                    nn.ConvTranspose2d(width + skip, out, 4, 2, 1),
                    nn.Identity() if last else nn.GroupNorm(8, out),
                    nn.Identity() if last else nn.LeakyReLU(0.2),
                )
            )
        self.ups = nn.ModuleList(ups)
        self.to_image = nn.Conv2d(32, 3, 3, padding=1)

    @property
    def image_size(self) -> int:
        return self.config.image_size

    @staticmethod
    def _run(trunk: nn.ModuleList, x: torch.Tensor) -> list[torch.Tensor]:
        features = []
        for layer in trunk:
            x = layer(x)
            features.append(x)
        return features

    def _gaussian(self, head: nn.Linear, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_var = head(features.flatten(1)).chunk(2, dim=1)
        return mean, log_var.clamp(-10, 6)

    def _decode(self, z: torch.Tensor, context: list[torch.Tensor], current: torch.Tensor) -> torch.Tensor:
        """The goal image for latent z; with `predict_difference`, current + the decoded difference (unclamped)."""
        h_x = F.leaky_relu(self.context_head(context[-1].flatten(1)), 0.2)
        x = self.decoder_input(torch.cat([z, h_x], 1)).view(len(z), self.config.channels[-1], 4, 4)
        skips = list(reversed(context))
        for level, up in enumerate(self.ups):
            if level < self.config.skip_levels:
                x = torch.cat([x, skips[level]], 1)
            if self.config.z_every_scale:
                x = torch.cat([x, z[:, :, None, None].expand(-1, -1, *x.shape[-2:])], 1)
            x = up(x)
        out = self.to_image(F.leaky_relu(x, 0.2))
        if self.config.predict_difference:
            return current + torch.tanh(out)
        return torch.sigmoid(out)

    def loss(self, current: torch.Tensor, goal: torch.Tensor, step: int) -> tuple[torch.Tensor, dict]:
        """Negative ELBO of a batch (summed squared error per image + warmed-up beta * free-bits KL)."""
        context = self._run(self.context, current)
        prior_mean, prior_log_var = self._gaussian(self.prior_head, context[-1])
        post = self._run(self.posterior_trunk, torch.cat([current, goal], 1))[-1]
        mean, log_var = self._gaussian(self.posterior_head, post)
        z = mean + torch.randn_like(mean) * (0.5 * log_var).exp()
        reconstruction = self._decode(z, context, current)
        recon = ((reconstruction - goal) ** 2).sum(dim=(1, 2, 3)).mean()
        kl = 0.5 * (prior_log_var - log_var + (log_var.exp() + (mean - prior_mean) ** 2) / prior_log_var.exp() - 1)
        kl_per_dim = kl.mean(0)
        kl_total = torch.clamp(kl_per_dim, min=self.config.free_bits).sum()
        beta = self.config.beta * min(1.0, (step + 1) / max(1, self.config.kl_warmup_steps))
        return recon + beta * kl_total, {"reconstruction": recon.item(), "kl": kl_per_dim.sum().item(), "beta": beta}

    @torch.no_grad()
    def sample_goals(
        self,
        images: torch.Tensor,
        num_samples: int = 8,
        temperature: float = 1.0,
        generator: torch.Generator | Sequence[torch.Generator] | None = None,
    ) -> torch.Tensor:
        """(B, 3, S, S) in [0, 1] -> (B, num_samples, 3, S, S): z ~ p(z | x) with std x temperature.

        `generator`: one for the batch, or B, one per image (image i's noise then comes from generator i only).
        """
        images = check_images(images, self.image_size).to(next(self.parameters()).device)
        check_sampling_arguments(num_samples, temperature)
        b = len(images)
        per_image = per_image_generators(generator, b)
        repeated = images.repeat_interleave(num_samples, 0)
        context = self._run(self.context, repeated)
        mean, log_var = self._gaussian(self.prior_head, context[-1])
        if per_image is not None:
            shape = (num_samples, *mean.shape[1:])
            noise = torch.cat([torch.randn(shape, generator=g, device=mean.device) for g in per_image])
        elif generator is not None:
            noise = torch.randn(mean.shape, generator=generator, device=mean.device)
        else:
            noise = torch.randn_like(mean)
        z = mean + temperature * noise * (0.5 * log_var).exp()
        goals = self._decode(z, context, repeated).clamp(0, 1)
        return goals.view(b, num_samples, *goals.shape[1:])
