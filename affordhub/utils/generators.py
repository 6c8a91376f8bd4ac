"""Per-image random streams for batched sampling.

A goal sampler's `generator` argument is either one `torch.Generator` (the whole batch draws from it, so an image's
goals depend on what else is in the batch) or a sequence of generators, one per image: image i then draws only
from generator i, so its goals are those of a batch holding that image alone with that generator (up to the float
rounding of the batched network). Exploration samples the goals of a whole round in one call this way and every
episode's goal stays a function of its own seed.
"""

from __future__ import annotations

from collections.abc import Sequence


def per_image_generators(generator, batch_size: int) -> list | None:
    """`generator` as a list of `batch_size` per-image generators, or None when it is one generator (or None).

    Raises ValueError when a sequence of generators does not have one per image.
    """
    if generator is None or not isinstance(generator, Sequence):
        return None
    generators = list(generator)
    if len(generators) != batch_size:
        raise ValueError(f"got {len(generators)} generators for a batch of {batch_size} images (one per image)")
    return generators
