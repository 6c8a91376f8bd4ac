"""Drawing one token per row from a prior's logits: temperature, top-k, nucleus, seeded per group of rows."""

from __future__ import annotations

import torch


def sample_from_logits(
    logits: torch.Tensor,
    temperature: float = 1.0,
    top_k: int | None = None,
    top_p: float | None = None,
    generator: torch.Generator | list[torch.Generator] | None = None,
) -> torch.Tensor:
    """One token per row of `logits` (B, V): temperature, then optional top-k and nucleus (top-p) filtering.

    temperature 0 means greedy. `generator`: one generator for every row, or a list of G generators for G equal
    contiguous groups of rows (group g, e.g. the samples of image g, draws from generator g only). A generator on
    another device than the logits is honoured by sampling there.
    """
    logits = logits.float()
    if temperature == 0:
        return logits.argmax(-1)
    if temperature < 0:
        raise ValueError(f"temperature must be >= 0, got {temperature}")
    if temperature != 1:  # dividing by 1 would only copy the logits
        logits = logits / temperature
    if top_k is not None:
        if top_k < 1:
            raise ValueError(f"top_k must be >= 1, got {top_k}")
        kth = torch.topk(logits, min(top_k, logits.shape[-1]), dim=-1).values[:, -1:]
        logits = logits.masked_fill(logits < kth, float("-inf"))
    if top_p is not None:
        if not 0 < top_p <= 1:
            raise ValueError(f"top_p must be in (0, 1], got {top_p}")
        sorted_logits, order = torch.sort(logits, descending=True, dim=-1)
        cumulative = sorted_logits.softmax(-1).cumsum(-1)
        remove = cumulative - sorted_logits.softmax(-1) >= top_p  # keep the smallest set reaching top_p
        logits = logits.masked_fill(remove.scatter(1, order, remove), float("-inf"))
    probs = logits.softmax(-1)
    if isinstance(generator, list):
        if len(probs) % len(generator):
            raise ValueError(f"{len(probs)} rows cannot be split into {len(generator)} equal groups")
        groups = probs.view(len(generator), -1, probs.shape[-1])
        return torch.cat([_multinomial(group, g) for group, g in zip(groups, generator)])
    return _multinomial(probs, generator)


def _multinomial(probs: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """One index per row of `probs` (B, V) drawn from `generator`, on the generator's device."""
    if generator is not None and generator.device != probs.device:
        return torch.multinomial(probs.to(generator.device), 1, generator=generator).squeeze(1).to(probs.device)
    return torch.multinomial(probs, 1, generator=generator).squeeze(1)
