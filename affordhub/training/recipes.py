"""Training recipes: how a preset is trained, under the preset's own name.

A preset (`affordhub.policies.affordance.PRESETS`) names the model; the recipe of the same name adds the data and
the schedule that train it: simulated episodes, VQ-VAE and prior steps and batches, and the pairs each stage
learns from.

- `demo`: what `affordhub demo` trains, sized to its ~15-minute budget on a 2-core CPU: 400 episodes.
- `cpu`: what `experiment table2 --budget full` trains: 1200 episodes and 400 prior steps.

Both presets are one model, `small` with cell-local codes and a move goal (`configuration_affordance.MOVE_GOAL`): a
VQ-VAE on 4-px cells (16x16 codes at 64 px) with a codebook of 1024, then a prior that names one object's cells and
how far they move, trained on (first frame, last frame) pairs; where it moves them is scored partly by a pointer over
the cells the object would cover (`prior_move_pointer`, `prior_move_footprint`; docs/results/goal_metrics/). Only
data and steps differ.
`train_recipe` runs both stages; the same runs from the command line are printed by `recipe_commands`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from affordhub.data.relabel import PairGap


@dataclass(frozen=True)
class GoalRecipe:
    """How the preset `name` is trained: simulated episodes, VQ-VAE and prior steps and batches.

    `vqvae_pairs` / `prior_pairs` cut each stage's training pairs (the VQ-VAE reconstructs both images of a pair,
    so every frame counts; the prior learns p(goal | current) from the pairs it is given), mirrored left-right half
    of the time when `hflip`; `temperature` / `top_k` are the sampling settings its figures were measured with.
    """

    name: str
    sim_episodes: int
    vqvae_steps: int
    vqvae_batch_size: int
    prior_steps: int
    prior_batch_size: int
    vqvae_pairs: PairGap = PairGap.last()
    prior_pairs: PairGap = PairGap.last()
    hflip: bool = True
    temperature: float = 1.0
    top_k: int | None = None

    def pair_options(self, stage: str) -> dict:
        """`FramePairDataset` keyword arguments of the training pairs of `stage` ("vqvae" or "prior")."""
        if stage not in ("vqvae", "prior"):
            raise ValueError(f"a recipe trains the 'vqvae' and 'prior' stages, not {stage!r}")
        return {"gap": self.vqvae_pairs if stage == "vqvae" else self.prior_pairs, "hflip": self.hflip}


_DEMO = GoalRecipe(
    "demo",
    sim_episodes=400,
    vqvae_steps=1500,
    vqvae_batch_size=16,
    prior_steps=100,
    prior_batch_size=32,
    prior_pairs=PairGap.first_last(),
)
RECIPES: dict[str, GoalRecipe] = {
    "demo": _DEMO,
    "cpu": replace(_DEMO, name="cpu", sim_episodes=1200, prior_steps=400),
}


def get_recipe(name: str) -> GoalRecipe:
    """The recipe called `name`; ValueError naming the known ones otherwise."""
    if name not in RECIPES:
        raise ValueError(f"unknown recipe {name!r}; choose one of {', '.join(RECIPES)}")
    return RECIPES[name]


def train_recipe(
    recipe: GoalRecipe | str,
    dataset_roots: Sequence[str | Path],
    out_dir: str | Path,
    seed: int = 0,
    resume: bool = False,
    progress: bool = True,
    **options,
):
    """Train the recipe's VQ-VAE (OUT/vqvae) then prior (OUT/prior) on `dataset_roots`; returns the prior's TrainResult.

    The policy folder is `result.policy_dir`. Extra keyword arguments are `TrainOptions` fields for both stages.
    """
    from affordhub.training.loop import train_prior, train_vqvae

    recipe = get_recipe(recipe) if isinstance(recipe, str) else recipe
    out_dir = Path(out_dir)
    vq_dir, prior_dir = out_dir / "vqvae", out_dir / "prior"
    vq = train_vqvae(
        dataset_roots,
        out_dir=vq_dir,
        preset=recipe.name,
        steps=recipe.vqvae_steps,
        seed=seed,
        batch_size=recipe.vqvae_batch_size,
        progress=progress,
        resume=resume and vq_dir.exists(),
        dataset_kwargs=recipe.pair_options("vqvae"),
        **options,
    )
    return train_prior(
        vq.out_dir,
        dataset_roots,
        out_dir=prior_dir,
        preset=recipe.name,
        steps=recipe.prior_steps,
        seed=seed,
        batch_size=recipe.prior_batch_size,
        progress=progress,
        resume=resume and prior_dir.exists(),
        dataset_kwargs=recipe.pair_options("prior"),
        **options,
    )


def recipe_commands(recipe: GoalRecipe | str, data: str = "data/sim", out: str = "runs") -> list[str]:
    """The `affordhub` command lines that train the recipe from scratch (data, VQ-VAE, prior)."""
    recipe = get_recipe(recipe) if isinstance(recipe, str) else recipe
    flip = " --hflip" if recipe.hflip else ""
    return [
        f"affordhub simdata {data} --episodes {recipe.sim_episodes} --workers 2 --exclude-eval-objects --image-format png",
        f"affordhub train vqvae --dataset {data} --preset {recipe.name} --steps {recipe.vqvae_steps} "
        f"--batch-size {recipe.vqvae_batch_size}{pair_flags(recipe.vqvae_pairs)}{flip} --out {out}/vqvae",
        f"affordhub train prior --vqvae {out}/vqvae --dataset {data} --preset {recipe.name} "
        f"--steps {recipe.prior_steps} --batch-size {recipe.prior_batch_size}{pair_flags(recipe.prior_pairs)}{flip}"
        f" --out {out}/prior",
    ]


def pair_flags(gap: PairGap) -> str:
    """The `affordhub train` options that select `gap`."""
    if gap.mode == "last":
        return " --last-frame-goal"
    if gap.mode == "start":
        return f" --start-goal {gap.max_seconds:g}"
    flags = f" --min-gap {gap.min_seconds:g}"
    return flags if gap.max_seconds is None else f"{flags} --max-gap {gap.max_seconds:g}"
