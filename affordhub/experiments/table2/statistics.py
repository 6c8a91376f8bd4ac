"""Table II's statistics: success over seeds with 95 % intervals, exploration statistics over seeds."""

from __future__ import annotations

import math


def _t_quantile_975(dof: int) -> float:
    table = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}
    return table.get(dof, 1.96 if dof > 30 else 2.2)


def seed_interval(rates: list[float], successes: int, trials: int) -> tuple[float, float, float]:
    """(mean, low, high) in percent: mean of per-seed rates, t interval over seeds (Wilson for one seed)."""
    from affordhub.evaluation import wilson_interval

    mean = sum(rates) / len(rates)
    if len(rates) == 1:
        low, high = wilson_interval(successes, trials)
        return mean, 100 * low, 100 * high
    sd = math.sqrt(sum((r - mean) ** 2 for r in rates) / (len(rates) - 1))
    half = _t_quantile_975(len(rates) - 1) * sd / math.sqrt(len(rates))
    return mean, max(0.0, mean - half), min(100.0, mean + half)


def summarize_over_seeds(evals: list[dict]) -> dict:
    """Per task and overall: mean over seeds with the 95 % interval, from per-seed evaluation summaries
    (`evaluate_position_mode`'s: "tasks" and "overall" entries with successes, episodes and pc_success)."""
    from affordhub.sim import TASK_NAMES

    row = {}
    for task in [*TASK_NAMES, "overall"]:
        cells = [e["overall"] if task == "overall" else e["tasks"][task] for e in evals]
        rates = [c["pc_success"] for c in cells]
        successes, trials = sum(c["successes"] for c in cells), sum(c["episodes"] for c in cells)
        mean, low, high = seed_interval(rates, successes, trials)
        row[task] = {
            "pc_success": mean,
            "ci95": [low, high],
            "successes": successes,
            "episodes": trials,
            "per_seed": rates,
        }
    return row


def mean_statistics(per_seed: list[dict]) -> dict:
    """`exploration_statistics` averaged over seeds, key by key (a key missing from a seed is left out of its mean)."""
    return {
        key: sum(s[key] for s in per_seed if key in s) / max(1, sum(key in s for s in per_seed)) for key in per_seed[0]
    }
