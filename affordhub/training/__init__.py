"""Training of the affordance model (VQ-VAE, then prior), its checkpoints and held-out metrics.

    from affordhub.training import train_vqvae, train_prior
    vq = train_vqvae(["data/sim"], out_dir="runs/vq", preset="small", steps=1500)
    prior = train_prior(vq.out_dir, ["data/sim"], out_dir="runs/prior", preset="small", steps=600)
    prior.policy_dir   # runs/prior/policy: AffordancePolicy.from_pretrained(prior.policy_dir)
"""

from .loop import TrainingError, TrainOptions, TrainResult, latest_checkpoint, train_prior, train_vqvae

__all__ = ["TrainingError", "TrainOptions", "TrainResult", "latest_checkpoint", "train_prior", "train_vqvae"]
