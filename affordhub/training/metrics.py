"""Held-out evaluation: VQ-VAE reconstruction PSNR / SSIM and codebook use; prior bits per code."""

from __future__ import annotations

import math

import numpy as np
import torch
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from affordhub.keys import OBS_GOAL_IMAGE, OBS_IMAGE
from affordhub.policies.affordance.vqvae import codebook_stats


def _images(batch: dict) -> torch.Tensor:
    return batch[OBS_IMAGE]


@torch.no_grad()
def evaluate_vqvae(policy, batches) -> dict:
    """Mean PSNR / SSIM (data range 1) of reconstructions, and usage / perplexity of the codebook over all batches."""
    psnrs, ssims, codes = [], [], []
    for batch in batches:
        images = _images(batch).to(policy.device, torch.float32)
        indices = policy.encode(images)
        reconstructions = policy.decode(indices)
        codes.append(indices.flatten().cpu())
        for target, recon in zip(images.cpu().numpy(), reconstructions.cpu().numpy()):
            target, recon = target.transpose(1, 2, 0), recon.transpose(1, 2, 0)
            psnrs.append(peak_signal_noise_ratio(target, recon, data_range=1.0))
            ssims.append(structural_similarity(target, recon, channel_axis=-1, data_range=1.0))
    if not codes:
        return {}
    stats = codebook_stats(torch.cat(codes), policy.config.codebook_size)
    return {
        "psnr": float(np.mean(np.minimum(psnrs, 100.0))),  # identical images give inf; cap it
        "ssim": float(np.mean(ssims)),
        "codebook_usage": stats["usage"],
        "codebook_perplexity": stats["perplexity"],
    }


@torch.no_grad()
def evaluate_prior(policy, batches) -> dict:
    """Negative log-likelihood of held-out goal codes given current codes, in bits per code."""
    total_nats, total_codes = 0.0, 0
    for batch in batches:
        current = policy.encode(batch[OBS_IMAGE]).flatten(1)
        goal = policy.encode(batch[OBS_GOAL_IMAGE]).flatten(1)
        total_nats += policy.prior.loss(current, goal).item() * goal.numel()
        total_codes += goal.numel()
    if not total_codes:
        return {}
    return {"bits_per_code": total_nats / total_codes / math.log(2)}
