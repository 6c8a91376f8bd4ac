"""Table II's budgets: how big every stage is (`BUDGETS`), and the budget with its exploration resized."""

from __future__ import annotations

from dataclasses import dataclass, replace

from affordhub.errors import AffordhubError


class ExperimentError(AffordhubError, ValueError):
    """An experiment request that cannot run (bad options, an output folder in the way)."""


@dataclass(frozen=True)
class Budget:
    """How big every stage of the experiment is."""

    name: str
    seeds: int
    goal_recipe: str  # the affordance model's recipe (`RECIPES`); the budget sets its episodes and steps
    sim_episodes: int
    vqvae_steps: int
    prior_steps: int
    baseline_steps: int  # at batch 16: as many training pairs as the VQ-VAE (batch 16) and prior (batch 32) see
    explore_episodes: int
    episode_steps: int
    episodes_per_round: int
    updates_per_round: int
    eval_episodes_per_goal: int
    curve_points: tuple[int, ...]
    curve_episodes_per_goal: int


BUDGETS = {
    # Sized for about 15 minutes on a quiet 2-core machine with 2 workers (the measured time is in README.md).
    "small": Budget(
        "small",
        seeds=1,
        goal_recipe="demo",
        sim_episodes=120,
        vqvae_steps=500,
        prior_steps=100,
        baseline_steps=700,  # 500 x 16 + 100 x 32 pairs
        explore_episodes=40,
        episode_steps=25,
        episodes_per_round=10,
        updates_per_round=40,
        eval_episodes_per_goal=5,
        curve_points=(20,),
        curve_episodes_per_goal=2,
    ),
    # The test suite's: every stage at toy size.
    "toy": Budget(
        "toy",
        seeds=1,
        goal_recipe="demo",
        sim_episodes=4,
        vqvae_steps=4,
        prior_steps=4,
        baseline_steps=4,
        explore_episodes=4,
        episode_steps=3,
        episodes_per_round=2,
        updates_per_round=2,
        eval_episodes_per_goal=1,
        curve_points=(2,),
        curve_episodes_per_goal=1,
    ),
    # The affordance model is exactly the `cpu` recipe; the baselines train on the same 1200 episodes.
    "full": Budget(
        "full",
        seeds=3,
        goal_recipe="cpu",
        sim_episodes=1200,
        vqvae_steps=1500,
        prior_steps=400,
        baseline_steps=2300,  # 1500 x 16 + 400 x 32 pairs
        explore_episodes=300,
        episode_steps=25,
        episodes_per_round=20,
        updates_per_round=60,
        eval_episodes_per_goal=25,
        curve_points=(75, 150, 225),
        curve_episodes_per_goal=5,
    ),
}


def resize_exploration(
    sizes: Budget,
    episodes: int | None = None,
    episodes_per_round: int | None = None,
    updates_per_round: int | None = None,
) -> Budget:
    """`sizes` with its exploration resized (`--episodes`, `--episodes-per-round`, `--updates-per-round`; None keeps
    the budget's). The learning-curve points keep their share of the run, on round boundaries, and the name says
    the budget was resized (it goes into table2.md and the model cards)."""
    if episodes is None and episodes_per_round is None and updates_per_round is None:
        return sizes
    total = sizes.explore_episodes if episodes is None else episodes
    per_round = sizes.episodes_per_round if episodes_per_round is None else episodes_per_round
    updates = sizes.updates_per_round if updates_per_round is None else updates_per_round
    if total < 1 or per_round < 1 or updates < 0:
        raise ExperimentError(
            f"--episodes ({total}) and --episodes-per-round ({per_round}) must be >= 1, --updates-per-round "
            f"({updates}) >= 0"
        )
    points = {per_round * round(point / sizes.explore_episodes * total / per_round) for point in sizes.curve_points}
    return replace(
        sizes,
        name=f"{sizes.name}, exploration resized",
        explore_episodes=total,
        episodes_per_round=per_round,
        updates_per_round=updates,
        curve_points=tuple(sorted(p for p in points if 0 < p < total)),
    )
