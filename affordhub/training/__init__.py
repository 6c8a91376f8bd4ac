"""Training of the affordance model (VQ-VAE, then prior), its checkpoints and held-out metrics.

    from affordhub.training import train_vqvae, train_prior
    vq = train_vqvae(["data/sim"], out_dir="runs/vq", preset="small", steps=1500)
    prior = train_prior(vq.out_dir, ["data/sim"], out_dir="runs/prior", preset="small", steps=600)
    prior.policy_dir   # runs/prior/policy: AffordancePolicy.from_pretrained(prior.policy_dir)

The `demo` and `cpu` presets also have a recipe of the same name (`RECIPES`: their data and steps; `demo` is what
`affordhub demo` trains, `cpu` what the Table II experiment trains):

    prior = train_recipe("cpu", ["data/sim"], out_dir="runs/cpu")   # runs/cpu/vqvae, then runs/cpu/prior
"""

from .loop import TrainingError, TrainOptions, TrainResult, latest_checkpoint, train_prior, train_vqvae
from .recipes import RECIPES, GoalRecipe, get_recipe, train_recipe

__all__ = [
    "RECIPES",
    "GoalRecipe",
    "TrainingError",
    "TrainOptions",
    "TrainResult",
    "get_recipe",
    "latest_checkpoint",
    "train_prior",
    "train_recipe",
    "train_vqvae",
]
