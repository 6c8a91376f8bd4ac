"""The paper's goal-model baselines, trained on the same (current, goal) pairs as the affordance model.

- `CVAEGoalModel` (`type: cvae`): conditional VAE, Sohn et al. 2015;
- `Pix2PixGoalModel` (`type: pix2pix`): U-Net + PatchGAN, dropout as the noise, Isola et al. 2017.

Both are packaged like the affordance policy (config.json + model.safetensors, from a folder, the HF cache or
the Hub via `huggingface_hub.PyTorchModelHubMixin`), load through `affordhub.goals.load_goal_sampler`, and
train with `affordhub train cvae|pix2pix` (`train_goal_model`).
"""

from affordhub.baselines.cvae import CVAEConfig, CVAEGoalModel
from affordhub.baselines.pix2pix import Pix2PixConfig, Pix2PixGoalModel
from affordhub.baselines.train import GOAL_MODELS, train_goal_model

__all__ = ["CVAEConfig", "CVAEGoalModel", "GOAL_MODELS", "Pix2PixConfig", "Pix2PixGoalModel", "train_goal_model"]
