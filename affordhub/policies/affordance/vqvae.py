"""VQ-VAE of van den Oord et al. (2017) with an EMA codebook, as used by the affordance model.

Encoder: `num_downsamples` 4x4 stride-2 convolutions, a 3x3 convolution, residual blocks (ReLU, 3x3, ReLU, 1x1),
a 1x1 projection to the codebook dimension. Decoder: the mirror image with 4x4 stride-2 transposed convolutions.

Quantizer: nearest codebook vector; the codebook follows an exponential moving average of the encoder outputs
assigned to each code (Appendix A of the VQ-VAE paper; gamma = 0.99) instead of a codebook loss, and the
commitment term beta * ||E(o) - sg[e]||^2 stays. Against codebook collapse the codebook is initialised from
the first batch of encoder outputs and codes whose EMA count drops below a threshold are restarted from
current encoder outputs. The quantizer always runs in float32, also under autocast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import nn


def _distributed() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


class EMAQuantizer(nn.Module):
    """Vector quantizer with EMA codebook updates, data-based init and dead-code restart."""

    def __init__(
        self,
        codebook_size: int,
        dim: int,
        decay: float = 0.99,
        epsilon: float = 1e-5,
        commitment_beta: float = 0.25,
        dead_code_threshold: float = 1.0,
    ):
        super().__init__()
        self.codebook_size = codebook_size
        self.dim = dim
        self.decay = decay
        self.epsilon = epsilon
        self.commitment_beta = commitment_beta
        self.dead_code_threshold = dead_code_threshold
        self.register_buffer("codebook", torch.randn(codebook_size, dim) / math.sqrt(dim))
        self.register_buffer("ema_count", torch.ones(codebook_size))
        self.register_buffer("ema_sum", self.codebook.clone())
        self.register_buffer("initialized", torch.zeros((), dtype=torch.bool))

    def indices(self, latents: torch.Tensor) -> torch.Tensor:
        """Nearest-code index for each row of `latents` (N, D) -> (N,)."""
        distances = (
            latents.pow(2).sum(1, keepdim=True) - 2 * latents @ self.codebook.t() + self.codebook.pow(2).sum(1)[None, :]
        )
        if distances.device.type == "cpu":  # torch's CPU argmin is not vectorised: numpy's is ~15x faster, same rule
            return torch.from_numpy(distances.detach().float().numpy().argmin(1))
        return distances.argmin(1)

    def lookup(self, indices: torch.Tensor) -> torch.Tensor:
        """Codebook vectors for integer `indices` of any shape -> (*shape, D)."""
        return F.embedding(indices, self.codebook)

    def _random_rows(self, latents: torch.Tensor, count: int) -> torch.Tensor:
        """`count` rows drawn from `latents` (with replacement when there are too few), identical on all ranks."""
        rows = latents[torch.randint(0, latents.shape[0], (count,), device=latents.device)]
        if _distributed():
            dist.broadcast(rows, src=0)
        return rows

    @property
    def _fresh_count(self) -> float:
        # EMA count given to a newly (re)started code: ten steps of grace before it counts as dead again
        # if nothing is assigned to it (the count decays by `decay` per unused step).
        return max(self.dead_code_threshold, self.epsilon) / self.decay**10

    @torch.no_grad()
    def _initialize(self, latents: torch.Tensor) -> None:
        """Data-based init: the codebook becomes random encoder outputs of the first training batch."""
        self.codebook.copy_(self._random_rows(latents, self.codebook_size))
        self.ema_count.fill_(self._fresh_count)
        self.ema_sum.copy_(self.codebook * self._fresh_count)
        self.initialized.fill_(True)

    @torch.no_grad()
    def _update_codebook(self, latents: torch.Tensor, indices: torch.Tensor) -> None:
        """EMA update of counts and sums with Laplace smoothing, then restart of dead codes."""
        one_hot = F.one_hot(indices, self.codebook_size).type_as(latents)
        counts = one_hot.sum(0)
        sums = one_hot.t() @ latents
        if _distributed():
            dist.all_reduce(counts)
            dist.all_reduce(sums)
        self.ema_count.mul_(self.decay).add_(counts, alpha=1 - self.decay)
        self.ema_sum.mul_(self.decay).add_(sums, alpha=1 - self.decay)
        total = self.ema_count.sum()
        smoothed = (self.ema_count + self.epsilon) / (total + self.codebook_size * self.epsilon) * total
        self.codebook.copy_(self.ema_sum / smoothed[:, None])

        dead = self.ema_count < self.dead_code_threshold
        if _distributed():
            dist.broadcast(dead, src=0)
        num_dead = int(dead.sum())
        if num_dead:
            fresh = self._random_rows(latents, num_dead)
            self.codebook[dead] = fresh
            self.ema_sum[dead] = fresh * self._fresh_count
            self.ema_count[dead] = self._fresh_count

    def forward(self, latents: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        """Quantize a (B, D, h, w) feature map.

        Returns the straight-through quantized map (B, D, h, w), the code indices (B, h, w), the commitment loss
        and batch statistics (`perplexity`, `usage` = fraction of the codebook used in this batch).
        """
        with torch.autocast(device_type=latents.device.type, enabled=False):
            latents = latents.float()
            b, d, h, w = latents.shape
            flat = latents.permute(0, 2, 3, 1).reshape(-1, d)
            if self.training:
                if not bool(self.initialized):
                    self._initialize(flat.detach())
                indices = self.indices(flat)
                self._update_codebook(flat.detach(), indices)
            else:
                indices = self.indices(flat)
            quantized = self.lookup(indices)
            commitment = self.commitment_beta * F.mse_loss(flat, quantized.detach())
            quantized = flat + (quantized - flat).detach()
            quantized = quantized.view(b, h, w, d).permute(0, 3, 1, 2).contiguous()
            stats = codebook_stats(indices, self.codebook_size)
        return quantized, indices.view(b, h, w), commitment, stats


def codebook_stats(indices: torch.Tensor, codebook_size: int) -> dict:
    """Perplexity exp(-sum p log p) of the code histogram, and the fraction of codes that occur."""
    counts = torch.bincount(indices.flatten(), minlength=codebook_size).float()
    probs = counts / counts.sum().clamp_min(1)
    perplexity = torch.exp(-(probs * torch.log(probs.clamp_min(1e-12))).sum())
    return {"perplexity": float(perplexity), "usage": float((counts > 0).float().mean())}


class ResidualBlock(nn.Module):
    """ReLU, 3x3 conv (1x1 when `local`), ReLU, 1x1 conv, added to the input."""

    def __init__(self, channels: int, res_channels: int, local: bool = False):
        super().__init__()
        self.block = nn.Sequential(
            nn.ReLU(),
            nn.Conv2d(channels, res_channels, 1 if local else 3, padding=0 if local else 1),
            nn.ReLU(),
            nn.Conv2d(res_channels, channels, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.block(x)


class Encoder(nn.Module):
    """Image (B, 3, H, W) in [-1, 1] -> latents (B, codebook_dim, H / 2**n, W / 2**n).

    With `local`, every convolution sees only its own 2**n x 2**n cell (2x2 stride-2 downsamplings, 1x1 convolutions
    after them), so a cell's code depends on that cell's pixels alone: a cell that did not change keeps its code.
    """

    def __init__(
        self,
        hidden: int,
        res_channels: int,
        num_res_blocks: int,
        num_downsamples: int,
        code_dim: int,
        local: bool = False,
    ):
        super().__init__()
        layers: list[nn.Module] = []
        in_channels = 3
        kernel, padding = (2, 0) if local else (4, 1)
        for i in range(num_downsamples):
            out_channels = hidden if i == num_downsamples - 1 else max(hidden // 2, 1)
            layers += [nn.Conv2d(in_channels, out_channels, kernel, stride=2, padding=padding), nn.ReLU()]
            in_channels = out_channels
        layers.append(nn.Conv2d(in_channels, hidden, 1 if local else 3, padding=0 if local else 1))
        layers += [ResidualBlock(hidden, res_channels, local) for _ in range(num_res_blocks)]
        layers += [nn.ReLU(), nn.Conv2d(hidden, code_dim, 1)]
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class Decoder(nn.Module):
    """Quantized latents (B, codebook_dim, h, w) -> image (B, 3, h * 2**n, w * 2**n), roughly in [-1, 1]."""

    def __init__(self, hidden: int, res_channels: int, num_res_blocks: int, num_upsamples: int, code_dim: int):
        super().__init__()
        layers: list[nn.Module] = [nn.Conv2d(code_dim, hidden, 3, padding=1)]
        layers += [ResidualBlock(hidden, res_channels) for _ in range(num_res_blocks)]
        layers.append(nn.ReLU())
        in_channels = hidden
        for i in range(num_upsamples):
            last = i == num_upsamples - 1
            out_channels = 3 if last else max(hidden // 2, 1)
            layers.append(nn.ConvTranspose2d(in_channels, out_channels, 4, stride=2, padding=1))
            if not last:
                layers.append(nn.ReLU())
            in_channels = out_channels
        if num_upsamples == 0:
            layers.append(nn.Conv2d(hidden, 3, 3, padding=1))
        self.net = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.net(z)


@dataclass
class VQVAEOutput:
    reconstruction: torch.Tensor  # (B, 3, H, W), unclamped, image scale [0, 1]
    indices: torch.Tensor  # (B, h, w)
    loss: torch.Tensor
    reconstruction_loss: torch.Tensor
    commitment_loss: torch.Tensor
    stats: dict


class VQVAE(nn.Module):
    """Encoder + EMA quantizer + decoder. Images go in and come out in [0, 1]."""

    def __init__(self, config):
        super().__init__()
        self.encoder = Encoder(
            config.vq_hidden_channels,
            config.vq_res_channels,
            config.vq_num_res_blocks,
            config.vq_num_downsamples,
            config.codebook_dim,
            config.vq_local_codes,
        )
        self.quantizer = EMAQuantizer(
            config.codebook_size,
            config.codebook_dim,
            config.ema_decay,
            config.ema_epsilon,
            config.commitment_beta,
            config.dead_code_threshold,
        )
        self.decoder = Decoder(
            config.vq_hidden_channels,
            config.vq_res_channels,
            config.vq_num_res_blocks,
            config.vq_num_downsamples,
            config.codebook_dim,
        )

    def forward(self, images: torch.Tensor) -> VQVAEOutput:
        """Reconstruct `images` (B, 3, H, W) in [0, 1]; the loss is MSE (in [-1, 1] scale) + commitment."""
        target = images * 2 - 1
        quantized, indices, commitment, stats = self.quantizer(self.encoder(target))
        decoded = self.decoder(quantized)
        reconstruction_loss = F.mse_loss(decoded.float(), target.float())
        return VQVAEOutput(
            reconstruction=(decoded + 1) / 2,
            indices=indices,
            loss=reconstruction_loss + commitment,
            reconstruction_loss=reconstruction_loss,
            commitment_loss=commitment,
            stats=stats,
        )

    @torch.no_grad()
    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """Images (B, 3, H, W) in [0, 1] -> code indices (B, h, w)."""
        latents = self.encoder(images * 2 - 1).float()
        b, d, h, w = latents.shape
        return self.quantizer.indices(latents.permute(0, 2, 3, 1).reshape(-1, d)).view(b, h, w)

    def code_vectors(self, indices: torch.Tensor) -> torch.Tensor:
        """Code indices (B, h, w) -> codebook vectors (B, D, h, w)."""
        return self.quantizer.lookup(indices).permute(0, 3, 1, 2).contiguous()

    @torch.no_grad()
    def decode(self, indices: torch.Tensor) -> torch.Tensor:
        """Code indices (B, h, w) -> images (B, 3, H, W) clamped to [0, 1]."""
        decoded = self.decoder(self.code_vectors(indices).to(self.decoder.net[0].weight.dtype))
        return ((decoded.float() + 1) / 2).clamp(0, 1)
