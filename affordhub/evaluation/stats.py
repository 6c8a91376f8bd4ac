"""Success-rate statistics and per-episode seeds for the evaluator.

Kept free of heavy imports: the CLI, the report writer and the tests use it directly.
"""

from __future__ import annotations

import math
import zlib

import numpy as np

# Two-sided 95% normal quantile (scipy.stats.norm.ppf(0.975)).
Z_95 = 1.959963984540054


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval for a binomial success rate, as fractions in [0, 1].

    Unlike the normal ("Wald") interval it stays inside [0, 1] and is not degenerate at 0/n or n/n,
    which matters at the paper's 20 trials per task (0/20 gives [0, 0.161], not [0, 0]).
    """
    if trials <= 0:
        raise ValueError(f"wilson_interval needs at least one trial, got {trials}")
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must be in [0, {trials}], got {successes}")
    p = successes / trials
    z2 = z * z
    centre = (p + z2 / (2 * trials)) / (1 + z2 / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials)) / (1 + z2 / trials)
    # Clamp the float round-off at the ends (0/n must give exactly 0, n/n exactly 1).
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return low, high


def episode_seed(seed: int, task: str, goal_index: int | None, trial: int) -> int:
    """Seed of one evaluation episode, derived only from (run seed, task, goal, trial).

    Independent of the task order, the worker count and which process runs the episode, so a
    result can be reproduced alone: `env.reset(seed=episode_seed(...))`. `goal_index=None` is the
    randomized-goal variant. Returns an int in [0, 2**31).
    """
    goal_key = 0 if goal_index is None else goal_index + 1
    entropy = [int(seed) & 0xFFFFFFFF, zlib.crc32(task.encode()), goal_key, int(trial)]
    return int(np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint32)[0] >> 1)
