"""Held-out evaluation: VQ-VAE reconstruction PSNR / SSIM, codebook use and code flicker; prior bits per code."""

from __future__ import annotations

import math

import numpy as np
import torch
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from affordhub.keys import OBS_GOAL_IMAGE, OBS_IMAGE
from affordhub.policies.affordance.vqvae import codebook_stats

# A cell counts as unchanged between two frames when none of its pixels moved by more than this (0-1 scale, per
# channel): rendering of the same scene is exact, so this only absorbs video/PNG rounding.
UNCHANGED_PIXEL_TOLERANCE = 4 / 255


def _images(batch: dict) -> torch.Tensor:
    return batch[OBS_IMAGE]


def code_flicker(
    current_images: torch.Tensor, goal_images: torch.Tensor, current_codes: torch.Tensor, goal_codes: torch.Tensor
) -> tuple[int, int]:
    """(cells whose code index changed although their pixels did not, cells whose pixels did not change).

    Images (B, 3, H, W) in [0, 1], codes (B, h, w) on a grid that divides the image. A stable code is what lets
    the prior copy the unchanged part of a scene; the ratio of the two counts is the VQ-VAE's "flicker".
    """
    b, _, height, width = current_images.shape
    h, w = current_codes.shape[-2:]
    moved = (current_images - goal_images).abs().amax(1).view(b, h, height // h, w, width // w).amax((2, 4))
    unchanged = moved.to(current_codes.device) <= UNCHANGED_PIXEL_TOLERANCE
    return int(((current_codes != goal_codes) & unchanged).sum()), int(unchanged.sum())


@torch.no_grad()
def evaluate_vqvae(policy, batches) -> dict:
    """Mean PSNR / SSIM (data range 1) of reconstructions, usage / perplexity of the codebook over all batches, and
    `code_flicker`: of the cells of a (current, goal) pair whose pixels did not change, the share whose code did."""
    psnrs, ssims, codes = [], [], []
    flickered, unchanged = 0, 0
    for batch in batches:
        images = _images(batch).to(policy.device, torch.float32)
        indices = policy.encode(images)
        goal_images = batch[OBS_GOAL_IMAGE].to(policy.device, torch.float32)
        counts = code_flicker(images, goal_images, indices, policy.encode(goal_images))
        flickered, unchanged = flickered + counts[0], unchanged + counts[1]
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
        **({"code_flicker": flickered / unchanged} if unchanged else {}),
    }


@torch.no_grad()
def evaluate_prior(policy, batches) -> dict:
    """Negative log-likelihood of held-out goal codes given current codes (and the change plan), in bits per code.

    With a change plan, `plan_bits` is the plan tokens' NLL in bits per token, and `bits_per_code` stays the goal
    codes' NLL given the true plan (their sum over a pair, divided by the codes, is the joint NLL).
    """
    total_nats, plan_nats, total_codes, plan_tokens = 0.0, 0.0, 0, 0
    move = bool(policy.config.prior_move_radius)
    for batch in batches:
        current = policy.encode(batch[OBS_IMAGE]).flatten(1)
        goal = policy.encode(batch[OBS_GOAL_IMAGE]).flatten(1)
        plan = policy.change_plan(batch[OBS_IMAGE], batch[OBS_GOAL_IMAGE])
        goal_loss, plan_loss = policy.prior.losses(current, goal, plan)
        goals = len(goal) if move else goal.numel()  # a move goal's loss is one offset per pair
        total_nats += goal_loss.item() * goals
        total_codes += goals
        if plan_loss is not None:
            plan_slots = plan[:, : policy.config.prior_plan_cells]
            plan_nats += plan_loss.item() * plan_slots.numel()
            plan_tokens += plan_slots.numel()
    if not total_codes:
        return {}
    return {
        ("offset_bits" if move else "bits_per_code"): total_nats / total_codes / math.log(2),
        **({"plan_bits": plan_nats / plan_tokens / math.log(2)} if plan_tokens else {}),
    }
