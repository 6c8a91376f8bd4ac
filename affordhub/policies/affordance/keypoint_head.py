"""A pixel keypoint action head: o_t and o_g stacked -> convolutions -> spatial soft-argmax keypoints -> MLP -> action.

Not the paper's head (that is `ActionHead`, on the frozen VQ code vectors); an option beside it
(`AffordanceConfig.action_head_type = "keypoint"`). Position-mode actions are absolute end-effector targets, and
the overhead camera maps table positions to image positions almost linearly, so "where is the object now, where
does the goal show it" is the quantity an action needs. The head sees, per pixel, o_t, o_g, their difference and
two CoordConv channels (Liu et al. 2018), and turns each of `action_keypoints` feature maps into an expected image
position by a spatial soft-argmax (Levine et al. 2016, "End-to-end training of deep visuomotor policies"); the
keypoint coordinates go through the same MLP widths as the paper's head (`action_hidden_dims`) to the action.
Trained end to end by the same relabelled BC (MSE on the executed actions).
"""

from __future__ import annotations

import torch
from torch import nn


class SpatialSoftArgmax(nn.Module):
    """(B, K, H, W) feature maps -> (B, K, 2) expected (x, y) positions in [-1, 1], with a learned temperature."""

    def __init__(self):
        super().__init__()
        self.log_temperature = nn.Parameter(torch.zeros(()))

    def reset_parameters(self) -> None:
        """Temperature 1."""
        nn.init.zeros_(self.log_temperature)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        b, k, h, w = features.shape
        weights = torch.softmax(features.flatten(2) / self.log_temperature.exp(), dim=-1).view(b, k, h, w)
        xs = torch.linspace(-1.0, 1.0, w, device=features.device, dtype=features.dtype)
        ys = torch.linspace(-1.0, 1.0, h, device=features.device, dtype=features.dtype)
        return torch.stack([(weights.sum(2) * xs).sum(-1), (weights.sum(3) * ys).sum(-1)], -1)


def coordinate_channels(batch: int, height: int, width: int, like: torch.Tensor) -> torch.Tensor:
    """CoordConv's two channels: x and y in [-1, 1], (B, 2, H, W)."""
    ys = torch.linspace(-1.0, 1.0, height, device=like.device, dtype=like.dtype)
    xs = torch.linspace(-1.0, 1.0, width, device=like.device, dtype=like.dtype)
    grid_y, grid_x = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([grid_x, grid_y]).expand(batch, 2, height, width)


class KeypointActionHead(nn.Module):
    """Goal-conditioned action head on pixels: (o_t, o_g) images -> keypoints -> MLP -> action.

    Input channels: o_t (3), o_g (3), o_g - o_t (3), x and y coordinates (2). A stride-2 5x5 and a stride-2 3x3
    convolution of `action_conv_channels`, then a 3x3 one giving `action_keypoints` maps at a quarter resolution;
    their soft-argmax positions (2 per keypoint) feed ReLU MLP layers `action_hidden_dims` -> `action_dim`.
    """

    takes_pixels = True

    def __init__(self, config):
        super().__init__()
        width = config.action_conv_channels
        self.features = nn.Sequential(
            nn.Conv2d(11, width, 5, stride=2, padding=2),
            nn.ReLU(),
            nn.Conv2d(width, width, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(width, config.action_keypoints, 3, padding=1),
        )
        self.keypoints = SpatialSoftArgmax()
        widths = [2 * config.action_keypoints, *config.action_hidden_dims]
        layers: list[nn.Module] = []
        for width_in, width_out in zip(widths[:-1], widths[1:]):
            layers += [nn.Linear(width_in, width_out), nn.ReLU()]
        layers.append(nn.Linear(widths[-1], config.action_dim))
        self.mlp = nn.Sequential(*layers)

    def keypoint_positions(self, current_images: torch.Tensor, goal_images: torch.Tensor) -> torch.Tensor:
        """Images (B, 3, H, W) in [0, 1] of o_t and o_g -> keypoints (B, action_keypoints, 2) in [-1, 1]."""
        b, _, h, w = current_images.shape
        stacked = torch.cat(
            [current_images, goal_images, goal_images - current_images, coordinate_channels(b, h, w, current_images)],
            1,
        )
        return self.keypoints(self.features(stacked))

    def forward(self, current_images: torch.Tensor, goal_images: torch.Tensor) -> torch.Tensor:
        """Images (B, 3, H, W) in [0, 1] of o_t and o_g -> action (B, action_dim)."""
        return self.mlp(self.keypoint_positions(current_images, goal_images).flatten(1))
