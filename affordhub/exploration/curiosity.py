"""Curiosity (Pathak et al. 2017, ICM) as an explorer: the forward model's error steers the actions.

ICM as in `pathak22/noreward-rl`: features phi = 4 x [conv 3x3, 32, stride 2, ELU] (512-d at 64x64), trained
only by the inverse model (phi_t, phi_{t+1}) -> a_t and the forward model (phi_t, a_t) -> phi_{t+1};
loss (1 - beta) L_inv + beta L_fwd with beta = 0.2, the forward loss 0.5 * mean squared error * feature size,
no gradient from the forward loss into the action. Our actions are continuous 4-D, so the inverse model
regresses them (MSE).

There is no RL learner here (every row of the experiment trains its policy by the same relabelled BC), so the
intrinsic reward steers actions directly: a third head, trained by MSE to the forward error the ICM actually
makes, predicts the error of a candidate action from phi_t; at each step the explorer draws candidate actions
(the policy's action plus exploration noise) and executes the one with the highest predicted error, i.e. a
one-step greedy maximisation of the intrinsic reward (MODELS.md: "pick the action with the highest predicted
forward error").
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from affordhub.utils.images import to_float

FORWARD_LOSS_WEIGHT = 0.2  # beta in noreward-rl (FORWARD_LOSS_WT)


class ICM(nn.Module):
    """Intrinsic curiosity module with an error predictor for candidate actions."""

    def __init__(self, image_size: int = 64, action_dim: int = 4, channels: int = 32, hidden: int = 256):
        super().__init__()
        layers: list[nn.Module] = []
        in_channels = 3
        for _ in range(4):
            layers += [nn.Conv2d(in_channels, channels, 3, stride=2, padding=1), nn.ELU()]
            in_channels = channels
        self.features = nn.Sequential(*layers, nn.Flatten())
        self.feature_dim = channels * (image_size // 16) ** 2
        self.inverse = nn.Sequential(nn.Linear(2 * self.feature_dim, hidden), nn.ReLU(), nn.Linear(hidden, action_dim))
        self.forward_model = nn.Sequential(
            nn.Linear(self.feature_dim + action_dim, hidden), nn.ReLU(), nn.Linear(hidden, self.feature_dim)
        )
        self.error_predictor = nn.Sequential(
            nn.Linear(self.feature_dim + action_dim, hidden), nn.ReLU(), nn.Linear(hidden, 1)
        )

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """uint8 (B, S, S, 3) or float (B, 3, S, S) in [0, 1] images -> features (B, feature_dim)."""
        if images.dtype == torch.uint8:
            images = to_float(images)
        return self.features(images)

    def forward_error(self, phi: torch.Tensor, actions: torch.Tensor, phi_next: torch.Tensor) -> torch.Tensor:
        """Per-transition forward loss 0.5 * mean((f(phi, a) - phi'))^2 * feature_dim (the intrinsic reward)."""
        predicted = self.forward_model(torch.cat([phi, actions], 1))
        return 0.5 * ((predicted - phi_next) ** 2).mean(1) * self.feature_dim

    def loss(self, frames: torch.Tensor, actions: torch.Tensor, next_frames: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """ICM loss on a batch of transitions, plus the error predictor's regression of the forward error."""
        phi, phi_next = self.encode(frames), self.encode(next_frames)
        inverse_loss = F.mse_loss(self.inverse(torch.cat([phi, phi_next], 1)), actions)
        errors = self.forward_error(phi, actions, phi_next.detach())
        forward_loss = errors.mean()
        predicted = self.error_predictor(torch.cat([phi.detach(), actions], 1)).squeeze(1)
        predictor_loss = F.mse_loss(predicted, errors.detach())
        loss = (1 - FORWARD_LOSS_WEIGHT) * inverse_loss + FORWARD_LOSS_WEIGHT * forward_loss + predictor_loss
        return loss, {
            "icm_inverse": inverse_loss.item(),
            "icm_forward": forward_loss.item(),
            "icm_predictor": predictor_loss.item(),
        }

    @torch.no_grad()
    def predicted_error(self, image: torch.Tensor, candidates: torch.Tensor) -> torch.Tensor:
        """The predicted forward error of each candidate action (C, 4) from one image (1, S, S, 3) uint8."""
        phi = self.encode(image).expand(len(candidates), -1)
        return self.error_predictor(torch.cat([phi, candidates], 1)).squeeze(1)


class CuriosityTrainer:
    """Adam on the ICM over the buffer's transitions (o_t, a_t, o_{t+1}), t < T - 1 (o_T is after the retreat)."""

    def __init__(self, icm: ICM, lr: float = 1e-3, batch_size: int = 64):
        self.icm = icm
        self.batch_size = batch_size
        self.optimizer = torch.optim.Adam(icm.parameters(), lr=lr)
        self._frames: list[torch.Tensor] = []
        self._actions: list[torch.Tensor] = []

    def add(self, episode) -> None:
        """Keep an episode's frames and actions (only the transitions between policy frames are used)."""
        if episode.num_actions >= 2:
            self._frames.append(torch.from_numpy(episode.frames[: episode.num_actions]))
            self._actions.append(torch.from_numpy(episode.actions[: episode.num_actions - 1].astype("float32")))

    def update(self, steps: int, generator: torch.Generator) -> dict:
        """`steps` ICM updates on uniformly drawn transitions; mean losses."""
        if not self._actions or steps < 1:
            return {}
        lengths = torch.tensor([len(a) for a in self._actions])
        offsets = torch.cumsum(lengths, 0)
        frame_offsets = torch.cumsum(lengths + 1, 0) - (lengths + 1)
        frames, actions = torch.cat(self._frames), torch.cat(self._actions)
        totals: dict[str, float] = {}
        self.icm.train()
        for _ in range(steps):
            flat = torch.randint(int(offsets[-1]), (self.batch_size,), generator=generator)
            episode = torch.searchsorted(offsets, flat, right=True)
            t = flat - (offsets[episode] - lengths[episode])
            index = frame_offsets[episode] + t
            loss, parts = self.icm.loss(frames[index], actions[flat], frames[index + 1])
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            for key, value in parts.items():
                totals[key] = totals.get(key, 0.0) + value / steps
        self.icm.eval()
        return totals
