"""Training recipes for the goal model: a preset (model size) plus how much data and how many steps.

- `small`: what `affordhub demo` trains, sized to its ~15-minute budget on a 2-core CPU.
- `cpu`: the longer CPU recipe the Table II experiment uses (about 30-40 minutes of training on a quiet 2-core
  machine, estimated from the demo's measured step rates: see docs/model.md).

Both use the `small` architecture; the ablation behind them is in docs/model.md (*Goal quality: the recipe*).
`train_recipe` runs both stages; the same runs from the command line are printed by `recipe_commands`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class GoalRecipe:
    """A preset plus the data and steps to train it: simulated episodes, VQ-VAE and prior steps and batches.

    Training pairs are (any frame, the episode's last frame) when `last_frame_goal`, mirrored left-right half
    of the time when `hflip`; `temperature` / `top_k` are the sampling settings its figures were measured with.
    """

    name: str
    preset: str
    sim_episodes: int
    vqvae_steps: int
    vqvae_batch_size: int
    prior_steps: int
    prior_batch_size: int
    last_frame_goal: bool = True
    hflip: bool = True
    temperature: float = 1.0
    top_k: int | None = None

    def pair_options(self) -> dict:
        """`FramePairDataset` keyword arguments of the recipe's training pairs."""
        from affordhub.data import PairGap

        return {"gap": PairGap.last() if self.last_frame_goal else PairGap.paper_default(), "hflip": self.hflip}


RECIPES: dict[str, GoalRecipe] = {
    "small": GoalRecipe(
        "small", "small", sim_episodes=400, vqvae_steps=1500, vqvae_batch_size=16, prior_steps=600, prior_batch_size=32
    ),
    "cpu": GoalRecipe(
        "cpu", "small", sim_episodes=1200, vqvae_steps=1500, vqvae_batch_size=16, prior_steps=2400, prior_batch_size=32
    ),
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
    pairs = recipe.pair_options()
    vq_dir, prior_dir = out_dir / "vqvae", out_dir / "prior"
    vq = train_vqvae(
        dataset_roots,
        out_dir=vq_dir,
        preset=recipe.preset,
        steps=recipe.vqvae_steps,
        seed=seed,
        batch_size=recipe.vqvae_batch_size,
        progress=progress,
        resume=resume and vq_dir.exists(),
        dataset_kwargs=pairs,
        **options,
    )
    return train_prior(
        vq.out_dir,
        dataset_roots,
        out_dir=prior_dir,
        preset=recipe.preset,
        steps=recipe.prior_steps,
        seed=seed,
        batch_size=recipe.prior_batch_size,
        progress=progress,
        resume=resume and prior_dir.exists(),
        dataset_kwargs=pairs,
        **options,
    )


def recipe_commands(recipe: GoalRecipe | str, data: str = "data/sim", out: str = "runs") -> list[str]:
    """The `affordhub` command lines that train the recipe from scratch (data, VQ-VAE, prior)."""
    recipe = get_recipe(recipe) if isinstance(recipe, str) else recipe
    pairs = (" --last-frame-goal" if recipe.last_frame_goal else "") + (" --hflip" if recipe.hflip else "")
    return [
        f"affordhub simdata {data} --episodes {recipe.sim_episodes} --workers 2 --exclude-eval-objects --image-format png",
        f"affordhub train vqvae --dataset {data} --preset {recipe.preset} --steps {recipe.vqvae_steps} "
        f"--batch-size {recipe.vqvae_batch_size}{pairs} --out {out}/vqvae",
        f"affordhub train prior --vqvae {out}/vqvae --dataset {data} --preset {recipe.preset} "
        f"--steps {recipe.prior_steps} --batch-size {recipe.prior_batch_size}{pairs} --out {out}/prior",
    ]
