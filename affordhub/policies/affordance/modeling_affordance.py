"""The `affordance` LeRobot policy: VQ-VAE + autoregressive prior + goal-conditioned action head.

`sample_goals` imagines goal images for a scene (encode -> prior samples goal codes -> decode). `select_action`
runs the paper's policy head on the codes of o_t and o_g (a given `observation.goal_image`, or one goal per
episode sampled from the prior, which `lerobot-eval` then writes as a predicted video). `forward` trains
whichever part `config.stage` names; the other parts stay frozen (no gradients, eval mode: the VQ codebook's
EMA does not move while the prior trains), whether `affordhub train` or `lerobot-train` runs the step.

Checkpoints are `config.json` + `model.safetensors` (+ processors, `training_metadata.json`, `README.md`);
`checkpoint.py` loads and validates them and never unpickles anything.
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import nn

from affordhub.keys import ACTION, OBS_GOAL_IMAGE, OBS_IMAGE, OBS_STATE
from affordhub.utils.bounds import check_sampling_arguments

from .checkpoint import METADATA_NAME, CheckpointError, load_checkpoint, load_weights_into
from .configuration_affordance import AffordanceConfig
from .keypoint_head import KeypointActionHead, StateKeypointActionHead, StateKeypointEnsemble
from .prior import AffordancePrior, PriorConfig
from .prior_plan import change_plan, move_plan
from .spatial_head import SpatialActionHead
from .vqvae import VQVAE

__all__ = ["ActionHead", "AffordancePolicy", "CheckpointError", "make_action_head"]


class ActionHead(nn.Module):
    """Goal-conditioned policy head of the paper: latents of o_t and o_g -> MLP -> action.

    Each code is represented by its (frozen) codebook vector, projected by a 1x1 convolution to
    `action_code_channels`; the two flattened maps are concatenated (2 * h * w * channels = 2048 for both
    presets) and go through ReLU MLP layers `action_hidden_dims` -> `action_dim`.
    """

    takes_pixels = False
    takes_state = False

    def __init__(self, config: AffordanceConfig):
        super().__init__()
        self.project = nn.Conv2d(config.codebook_dim, config.action_code_channels, 1)
        widths = [2 * config.num_codes * config.action_code_channels, *config.action_hidden_dims]
        layers: list[nn.Module] = []
        for width_in, width_out in zip(widths[:-1], widths[1:]):
            layers += [nn.Linear(width_in, width_out), nn.ReLU()]
        layers.append(nn.Linear(widths[-1], config.action_dim))
        self.mlp = nn.Sequential(*layers)

    def forward(self, current_vectors: torch.Tensor, goal_vectors: torch.Tensor) -> torch.Tensor:
        """Codebook vectors (B, D, h, w) of o_t and o_g -> action (B, action_dim)."""
        features = torch.cat([self.project(current_vectors).flatten(1), self.project(goal_vectors).flatten(1)], 1)
        return self.mlp(features)


def make_action_head(config: AffordanceConfig) -> nn.Module:
    """The head `config.action_head_type` names: the paper's `ActionHead` ("mlp"), `KeypointActionHead`,
    `StateKeypointActionHead` ("keypoint_state"; `StateKeypointEnsemble` for `action_ensemble` > 1) or
    `SpatialActionHead` ("spatial": one primitive per plan, `spatial_head.py`)."""
    if config.action_ensemble > 1:
        return StateKeypointEnsemble(config)
    heads = {
        "mlp": ActionHead,
        "keypoint": KeypointActionHead,
        "keypoint_state": StateKeypointActionHead,
        "spatial": SpatialActionHead,
    }
    return heads[config.action_head_type](config)


class AffordancePolicy(PreTrainedPolicy):
    """VQ-VAE + Transformer affordance model packaged as a LeRobot policy."""

    config_class = AffordanceConfig
    name = "affordance"

    def __init__(self, config: AffordanceConfig, dataset_stats: dict | None = None, dataset_meta=None, **kwargs):
        super().__init__(config)
        if dataset_meta is not None:
            _check_dataset(config, dataset_meta)
        self.vqvae = VQVAE(config)
        self.prior = AffordancePrior(PriorConfig.from_affordance_config(config))
        self.action_head = make_action_head(config)
        for name, module in self._stage_modules().items():
            module.requires_grad_(name == config.stage)
        self.dataset_stats = dataset_stats
        # Training provenance rendered into the model card: datasets, metrics, steps (see save_pretrained).
        self.training_metadata: dict = {}
        # Under lerobot-train (which passes dataset_meta) the policy records its own run: dataset and steps.
        self._lerobot_dataset = getattr(dataset_meta, "repo_id", None)
        self._optimizer_steps = 0
        self._batch_size: int | None = None
        # Where the processors of a loaded checkpoint live (source, Hub arguments): re-saving copies them (with
        # their normalization stats) instead of writing fresh ones.
        self._processor_source: tuple[str, dict] | None = None
        self._episode_goal_codes: torch.Tensor | None = None
        self._episode_goal_images: torch.Tensor | None = None  # decoded once per episode, for a pixel head
        # Planned actions (B, action_dim) not yet executed: a chunk is executed open loop before the next is planned.
        self._action_queue: deque[torch.Tensor] = deque()
        # lerobot-eval's prediction slot: the imagined goal codes (B, 1, 1, h, w) of the latest select_action.
        self.last_predicted_latents: torch.Tensor | None = None

    def _stage_modules(self) -> dict[str, nn.Module]:
        return {"vqvae": self.vqvae, "prior": self.prior, "action": self.action_head}

    def train(self, mode: bool = True) -> AffordancePolicy:
        """Train mode for the part `config.stage` trains; the frozen parts stay in eval mode."""
        super().train(mode)
        for name, module in self._stage_modules().items():
            if name != self.config.stage:
                module.eval()
        return self

    # ---------------------------------------------------------------- images <-> codes

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    @property
    def image_size(self) -> int:
        """Side of the square images the model takes and imagines (the `affordhub.goals.GoalSampler` interface)."""
        return self.config.image_size

    def _check_images(self, images: torch.Tensor, what: str = "images") -> torch.Tensor:
        if not torch.is_tensor(images) or images.ndim != 4 or images.shape[1] != 3:
            raise ValueError(
                f"{what} must be a float tensor (B, 3, H, W), got {getattr(images, 'shape', type(images))}"
            )
        if not images.is_floating_point():
            raise ValueError(f"{what} must be float in [0, 1], got dtype {images.dtype} (divide uint8 by 255)")
        size = self.config.image_size
        if tuple(images.shape[-2:]) != (size, size):
            raise ValueError(f"{what} are {images.shape[-2]}x{images.shape[-1]}, this model takes {size}x{size}")
        return images.to(self.device, torch.float32)

    def _autocast(self):
        enabled = self.config.use_amp and self.device.type == "cuda"
        return torch.autocast(device_type=self.device.type, dtype=torch.bfloat16, enabled=enabled)

    @torch.no_grad()
    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """Images (B, 3, H, W) in [0, 1] -> code indices (B, h, w)."""
        with self._autocast():
            return self.vqvae.encode(self._check_images(images))

    @torch.no_grad()
    def decode(self, codes: torch.Tensor) -> torch.Tensor:
        """Code indices (B, h, w) -> images (B, 3, H, W) in [0, 1]."""
        with self._autocast():
            return self.vqvae.decode(codes.to(self.device)).float()

    @torch.no_grad()
    def change_plan(self, current_images: torch.Tensor, goal_images: torch.Tensor) -> torch.Tensor | None:
        """The prior's change-plan tokens of (current, goal) image pairs (`prior_plan.change_plan`); None without a plan.

        For a move goal (`prior_move_radius` > 0) the move's tokens, the cells then the offset (`prior_plan.move_plan`).
        """
        if not self.config.prior_plan_cells:
            return None
        side = self.config.latent_size
        if self.config.prior_move_radius:
            return move_plan(
                self._check_images(current_images),
                self._check_images(goal_images, "goal images"),
                (side, side),
                self.config.prior_plan_cells,
                self.config.prior_move_radius,
            )
        return change_plan(
            self._check_images(current_images),
            self._check_images(goal_images, "goal images"),
            (side, side),
            self.config.prior_plan_cells,
            self.config.prior_plan_threshold,
        )

    def sample_goal_codes(
        self,
        images: torch.Tensor,
        num_samples: int = 8,
        temperature: float = 1.0,
        top_k: int | None = None,
        top_p: float | None = None,
        generator: torch.Generator | Sequence[torch.Generator] | None = None,
        copy_bias: float = 0.0,
    ) -> torch.Tensor:
        """Goal code grids sampled for each image: (B, 3, H, W) -> (B, num_samples, h, w).

        `copy_bias` shifts the prior's copy gate (logit; < 0 copies the scene less), for priors with the copy path.
        Arguments out of range (a non-finite or vanishing temperature, say) raise `SamplingError`
        (`affordhub.utils.bounds.check_sampling_arguments`).
        """
        if self.config.stage == "vqvae":
            raise RuntimeError(
                "this checkpoint has no trained prior (stage 'vqvae'); train it with `affordhub train prior`"
            )
        check_sampling_arguments(num_samples, temperature, top_k, top_p, copy_bias)
        codes = self.encode(images)
        b, h, w = codes.shape
        with self._autocast():
            goals = self.prior.sample(codes.flatten(1), num_samples, temperature, top_k, top_p, generator, copy_bias)
        return goals.view(b, num_samples, h, w)

    @torch.no_grad()
    def sample_goals(
        self,
        images: torch.Tensor,
        num_samples: int = 8,
        temperature: float = 1.0,
        top_k: int | None = None,
        top_p: float | None = None,
        generator: torch.Generator | Sequence[torch.Generator] | None = None,
        copy_bias: float = 0.0,
    ) -> torch.Tensor:
        """Imagine `num_samples` goal images per input: (B, 3, H, W) in [0, 1] -> (B, num_samples, 3, H, W) in [0, 1].

        Seeded through `generator` (sampling happens on the generator's device), so a fixed seed gives the
        same goals for the same weights; B generators, one per input, give each input its own stream (its goals
        are those it gets alone with its generator). `copy_bias`: see `sample_goal_codes`.
        """
        goals = self.sample_goal_codes(images, num_samples, temperature, top_k, top_p, generator, copy_bias)
        b, n, h, w = goals.shape
        decoded = self.decode(goals.view(b * n, h, w))
        return decoded.view(b, n, *decoded.shape[1:])

    # ---------------------------------------------------------------- LeRobot policy API

    def get_optim_params(self):
        """Parameters of the part that `config.stage` trains (the VQ codebook is EMA-updated, not optimised)."""
        return [p for p in self._stage_modules()[self.config.stage].parameters() if p.requires_grad]

    def reset(self) -> None:
        """Forget the goal sampled for the current episode(s) and the actions planned but not executed."""
        self._action_queue.clear()
        self._episode_goal_codes = None
        self._episode_goal_images = None
        self.last_predicted_latents = None

    def update(self) -> None:
        """Called by the training step after each optimizer step: counts the steps the model card reports."""
        self._optimizer_steps += 1

    @property
    def episode_goal_images(self) -> torch.Tensor | None:
        """The goals `select_action` is currently pursuing, decoded (B, 3, H, W), or None before the first call."""
        return None if self._episode_goal_codes is None else self.decode(self._episode_goal_codes)

    @torch.no_grad()
    def select_action(self, batch: dict[str, torch.Tensor], **kwargs) -> torch.Tensor:
        """One action (B, action_dim) for the current observation.

        Pops the next action of the current chunk; when none is left (always, for `action_chunk` 1), plans a new
        chunk with `predict_action_chunk` from this observation, so a chunk of k actions runs open loop and the
        policy re-plans every k steps (as lerobot's ACT with `n_action_steps` = its chunk size).
        """
        if self._action_queue and self._action_queue[0].shape[0] != batch[OBS_IMAGE].shape[0]:
            self._action_queue.clear()  # another batch of environments: plan afresh
        if not self._action_queue:
            self._action_queue.extend(self.predict_action_chunk(batch).transpose(0, 1))
        return self._action_queue.popleft()

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, torch.Tensor], **kwargs) -> torch.Tensor:
        """The next `action_chunk` actions (B, action_chunk, action_dim) from the current observation.

        Uses `observation.goal_image` when the batch has it (and `config.imagine_goals` is off); otherwise samples
        one goal per batch row from the prior at the first call after `reset()` and keeps it for the rest of the
        episode. A sampled goal is also left in `last_predicted_latents`, lerobot-eval's prediction slot.
        """
        images = batch[OBS_IMAGE]
        states = batch.get(OBS_STATE)
        current = self.encode(images)
        if OBS_GOAL_IMAGE in batch and not self.config.imagine_goals:
            goal_images = batch[OBS_GOAL_IMAGE]
            return self._action_chunk(current, self.encode(goal_images), images, goal_images, states)
        if self._episode_goal_codes is None or self._episode_goal_codes.shape[0] != current.shape[0]:
            self._episode_goal_codes = self.sample_goal_codes(images, num_samples=1)[:, 0]
            self._episode_goal_images = self.decode(self._episode_goal_codes) if self.action_head.takes_pixels else None
        self.last_predicted_latents = self._episode_goal_codes[:, None, None]
        return self._action_chunk(current, self._episode_goal_codes, images, self._episode_goal_images, states)

    @torch.no_grad()
    def decode_predicted_latents(self, latents: torch.Tensor) -> np.ndarray:
        """lerobot-eval's predicted video: goal codes (B, 1, T, h, w) gathered over a rollout -> frames
        (T, H, B * W, 3) uint8, the goal each of the B environments was pursuing at each step, side by side."""
        b, _, t, h, w = latents.shape
        codes = latents[:, 0].reshape(b * t, h, w)
        unique, inverse = torch.unique(codes, dim=0, return_inverse=True)
        decoded = self.decode(unique)
        images = decoded[inverse.to(decoded.device)].view(b, t, *decoded.shape[1:])
        frames = (images.clamp(0, 1) * 255 + 0.5).to(torch.uint8).permute(1, 3, 0, 4, 2)  # (T, H, B, W, 3)
        return frames.reshape(t, frames.shape[1], b * frames.shape[3], 3).cpu().numpy()

    def _action(
        self,
        current_codes: torch.Tensor,
        goal_codes: torch.Tensor,
        current_images: torch.Tensor | None = None,
        goal_images: torch.Tensor | None = None,
        states: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The head's action for o_t and o_g (B, action_dim): the first of `_action_chunk`'s."""
        return self._action_chunk(current_codes, goal_codes, current_images, goal_images, states)[:, 0]

    def _action_chunk(
        self,
        current_codes: torch.Tensor,
        goal_codes: torch.Tensor,
        current_images: torch.Tensor | None = None,
        goal_images: torch.Tensor | None = None,
        states: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The head's next actions for o_t and o_g, (B, action_chunk, action_dim): from their code grids (the
        paper's head) or, for a pixel head, from their images (a goal known only by its codes, e.g. imagined by the
        prior, is decoded); a head that reads the proprioceptive state also gets `states` (B, 4),
        `observation.state`. Heads without chunks give a chunk of one."""
        if self.action_head.takes_pixels:
            if current_images is None:
                raise ValueError(f"the {self.config.action_head_type} action head needs the images of o_t")
            if goal_images is None:
                goal_images = self.decode(goal_codes)
            images = (self._check_images(current_images), self._check_images(goal_images, "goal images"))
            if self.action_head.takes_state:
                if states is None:
                    raise ValueError(f"the {self.config.action_head_type} action head needs '{OBS_STATE}'")
                return self.action_head.chunk(*images, states.to(images[0].dtype))
            return self.action_head(*images)[:, None]
        vectors = self.vqvae.code_vectors
        return self.action_head(vectors(current_codes).detach(), vectors(goal_codes).detach())[:, None]

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        """Training loss of the part that `config.stage` names, and logging-friendly metrics.

        vqvae: reconstruction of `observation.image` (and `observation.goal_image` when present);
        prior: NLL of the goal codes given the current codes (reported in bits per code);
        action: MSE of the head's action against `action` (normalized by the preprocessor); with `action_chunk`
        k > 1, `action` holds the next k actions (B, k, action_dim), lerobot's `action_delta_indices`.
        """
        self._batch_size = int(batch[OBS_IMAGE].shape[0])
        if self.config.stage == "vqvae":
            images = self._check_images(batch[OBS_IMAGE], OBS_IMAGE)
            if OBS_GOAL_IMAGE in batch:
                images = torch.cat([images, self._check_images(batch[OBS_GOAL_IMAGE], OBS_GOAL_IMAGE)])
            with self._autocast():
                out = self.vqvae(images)
            return out.loss, {
                "reconstruction_loss": out.reconstruction_loss.item(),
                "commitment_loss": out.commitment_loss.item(),
                **out.stats,
            }
        current = self.encode(batch[OBS_IMAGE])
        goal = self.encode(batch[OBS_GOAL_IMAGE])
        if self.config.stage == "prior":
            plan = self.change_plan(batch[OBS_IMAGE], batch[OBS_GOAL_IMAGE])
            with self._autocast():
                goal_loss, plan_loss = self.prior.losses(current.flatten(1), goal.flatten(1), plan)
            loss = self.prior.combined_loss(goal_loss, plan_loss)
            goal_metric = "offset_bits" if self.config.prior_move_radius else "bits_per_code"
            metrics = {goal_metric: goal_loss.item() / math.log(2)}
            if plan_loss is not None:
                metrics["plan_bits"] = plan_loss.item() / math.log(2)
            return loss, metrics
        if ACTION not in batch:
            raise KeyError(f"stage 'action' needs '{ACTION}' in the batch")
        if getattr(self.action_head, "plans_primitives", False):
            raise ValueError(
                "the spatial action head learns from exploration primitives (affordhub explore), not from per-step "
                "action batches"
            )
        target = batch[ACTION].float().reshape(len(current), -1, self.config.action_dim)
        if self.action_head.takes_state:  # the head's own loss (several action hypotheses train winner-take-all)
            if OBS_STATE not in batch:
                raise KeyError(f"the {self.config.action_head_type} action head needs '{OBS_STATE}' in the batch")
            images = (self._check_images(batch[OBS_IMAGE]), self._check_images(batch[OBS_GOAL_IMAGE], "goal images"))
            loss = self.action_head.loss(*images, batch[OBS_STATE].float(), target)
        else:
            predicted = self._action(current, goal, batch[OBS_IMAGE], batch[OBS_GOAL_IMAGE])
            loss = F.mse_loss(predicted, target[:, 0].to(predicted.dtype))
        return loss, {"action_mse": loss.item()}

    # ---------------------------------------------------------------- saving

    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, torch.Tensor] | None = None) -> None:
        """config.json + model.safetensors (LeRobot), then processors, training metadata and the model card."""
        super()._save_pretrained(save_directory, state_dict=state_dict)
        from .model_card import render_model_card
        from .processor_affordance import load_affordance_pre_post_processors, make_affordance_pre_post_processors

        if self._processor_source is not None and self.dataset_stats is None:
            source, hub_kwargs = self._processor_source
            preprocessor, postprocessor = load_affordance_pre_post_processors(
                source, device=self.config.device, **hub_kwargs
            )
        else:
            preprocessor, postprocessor = make_affordance_pre_post_processors(self.config, self.dataset_stats)
        preprocessor.save_pretrained(save_directory)
        postprocessor.save_pretrained(save_directory)
        metadata = self._metadata_to_save()
        (save_directory / METADATA_NAME).write_text(json.dumps(metadata, indent=2))
        render_model_card(self.config, metadata).save(str(save_directory / "README.md"))

    def _metadata_to_save(self) -> dict:
        """`training_metadata`, plus the row of the current lerobot-train run (dataset, stage, steps, batch size).

        `affordhub train` writes its full record into `training_metadata` itself; a policy that lerobot's
        `make_policy` built (it passes the dataset's metadata) adds its own run here.
        """
        if self._lerobot_dataset is None or self._optimizer_steps == 0:
            return self.training_metadata
        previous = self.training_metadata
        row = {
            "stage": self.config.stage,
            "steps": self._optimizer_steps,
            "batch_size": self._batch_size,
            "trainer": "lerobot-train",
        }
        return {
            **previous,
            "datasets": list(dict.fromkeys([*previous.get("datasets", []), self._lerobot_dataset])),
            "training": [*previous.get("training", []), row],
        }

    # ---------------------------------------------------------------- loading

    @classmethod
    def from_pretrained(
        cls,
        pretrained_name_or_path: str | Path,
        *,
        config: AffordanceConfig | None = None,
        strict: bool = True,
        **kwargs,
    ) -> AffordancePolicy:
        """Load a policy from a folder, the Hugging Face cache (works with HF_HUB_OFFLINE=1) or the Hub.

        lerobot's `PreTrainedPolicy.from_pretrained` loads it, so each of its arguments (`revision`,
        `force_download`, `cache_dir`, `token`, `local_files_only`, ...) means what it means there, and the other
        keyword arguments go to `AffordancePolicy(config, **kwargs)`. affordhub adds its checks where lerobot
        lets it (`checkpoint.load_checkpoint`): `config.json` is validated first (`CheckpointError` naming the
        file); lerobot builds the policy before it reads the weights, so that one is built on the meta device (no
        memory) and `_load_as_safetensor` compares every tensor name and shape of `model.safetensors`'s header
        with it before the real policy is allocated, and refuses NaN or infinite weights. Nothing is unpickled.
        `strict=False` (lerobot's default; affordhub's is True) tolerates missing/unexpected tensor names,
        never wrong shapes.
        """
        return load_checkpoint(cls, super().from_pretrained, str(pretrained_name_or_path), config, strict, kwargs)

    @classmethod
    def _load_as_safetensor(
        cls, model: AffordancePolicy, model_file: str, map_location: str, strict: bool
    ) -> AffordancePolicy:
        """lerobot's hook for reading `model.safetensors` into the policy it built: `checkpoint.load_weights_into`."""
        return load_weights_into(cls, model, model_file, strict)


def _check_dataset(config: AffordanceConfig, dataset_meta) -> None:
    """The dataset lerobot-train reads must match the frame rate the pair gap was counted in, and hold the camera."""
    if int(dataset_meta.fps) != config.dataset_fps:
        raise ValueError(
            f"dataset {dataset_meta.repo_id} runs at {dataset_meta.fps} fps but the policy counts its pair gap at "
            f"dataset_fps={config.dataset_fps}: pass --policy.dataset_fps={dataset_meta.fps}"
        )
    cameras = list(getattr(dataset_meta, "camera_keys", []))
    if config.image_key not in cameras:
        raise ValueError(
            f"dataset {dataset_meta.repo_id} has no camera {config.image_key!r} (cameras: {', '.join(cameras) or 'none'}): "
            "pass --policy.image_key=<one of them>"
        )
    config.validate_features()
