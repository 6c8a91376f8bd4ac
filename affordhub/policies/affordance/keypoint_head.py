"""A pixel keypoint action head: o_t and o_g stacked -> convolutions -> spatial soft-argmax keypoints -> MLP -> action.

Not the paper's head (that is `ActionHead`, on the frozen VQ code vectors); an option beside it
(`AffordanceConfig.action_head_type = "keypoint"`). Position-mode actions are absolute end-effector targets, and
the overhead camera maps table positions to image positions almost linearly, so "where is the object now, where
does the goal show it" is the quantity an action needs. The head sees, per pixel, o_t, o_g, their difference and
two CoordConv channels (Liu et al. 2018), and turns each of `action_keypoints` feature maps into an expected image
position by a spatial soft-argmax (Levine et al. 2016, "End-to-end training of deep visuomotor policies"); the
keypoint coordinates go through the same MLP widths as the paper's head (`action_hidden_dims`) to the action.
Trained end to end by the same relabelled BC (MSE on the executed actions).

`StateKeypointActionHead` (`action_head_type = "keypoint_state"`) also takes the proprioceptive state
(`observation.state`, the env's `agent_pos`: end-effector x, y, z in m and gripper opening in m). From overhead the
image shows the hand's height poorly (and not at all while the arm starts out of view), yet a position-mode
expert's next waypoint is "where the hand is, plus at most one step toward the current sub-goal". So this head
feeds the state (mapped to the action's units) to the MLP beside the keypoints and outputs the position target as
the current end-effector position plus a learned offset (a residual in action units); the gripper command stays
absolute. With `action_modes = K > 1` it proposes K actions and scores them: one goal image can be reached by
different behaviours (a cube moved across the table was pushed, or picked and put down), and MSE on such data
learns their average, which does neither. Training is winner-take-all (multiple-choice learning, Guzman-Rivera et
al. 2012; relaxed as in Rupprecht et al. 2017): the hypothesis closest to the demonstrated action takes the loss
(the others a small share), and a classifier learns which one wins; acting takes the best-scored hypothesis.
With `action_chunk = k > 1` each hypothesis is a chunk of the next k actions (action chunking, ACT: Zhao et al.
2023), every position target an offset from the hand's position at t; BC regresses the next k executed actions of
the same trajectory (`affordhub.exploration.relabel.action_chunk_indices`), and the policy executes a chunk open
loop before it plans the next (`AffordancePolicy.select_action`).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

GRIPPER_MAX_OPENING = 0.08  # m, the Panda's fully open fingers (agent_pos[3] is in 0 .. 0.08)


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
    takes_state = False
    extra_mlp_inputs = 0  # the state head adds its normalized state here

    def __init__(self, config, outputs: int | None = None):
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
        widths = [2 * config.action_keypoints + self.extra_mlp_inputs, *config.action_hidden_dims]
        layers: list[nn.Module] = []
        for width_in, width_out in zip(widths[:-1], widths[1:]):
            layers += [nn.Linear(width_in, width_out), nn.ReLU()]
        layers.append(nn.Linear(widths[-1], outputs or config.action_dim))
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


def state_in_action_units(state: torch.Tensor) -> torch.Tensor:
    """`agent_pos` (B, 4) in m -> (B, 4): x, y, z as the position-mode action that targets them (the position box
    mapped onto [-1, 1], not clipped) and the gripper opening mapped onto [-1, 1] (-1 closed, +1 open)."""
    from affordhub.sim.scene import POSITION_BOX_HIGH, POSITION_BOX_LOW  # the simulator only when a state is used

    low = torch.as_tensor(POSITION_BOX_LOW, dtype=state.dtype, device=state.device)
    high = torch.as_tensor(POSITION_BOX_HIGH, dtype=state.dtype, device=state.device)
    xyz = 2.0 * (state[:, :3] - low) / (high - low) - 1.0
    gripper = 2.0 * state[:, 3:4] / GRIPPER_MAX_OPENING - 1.0
    return torch.cat([xyz, gripper], 1)


class StateKeypointActionHead(KeypointActionHead):
    """The keypoint head with the proprioceptive state: (o_t, o_g, s_t) -> action (see the module docstring).

    The MLP sees the keypoints and `state_in_action_units(s_t)` and outputs `action_modes` hypotheses (and, for
    more than one, their scores), each a chunk of `action_chunk` actions; in each action, the first three
    components are added to the current end-effector position in action units (the target is "here plus an
    offset"), the fourth is the gripper.
    """

    takes_state = True
    extra_mlp_inputs = 4
    relaxation = 0.05  # winner-take-all: the share of the loss the losing hypotheses get (all of them together)

    def __init__(self, config):
        self.modes = int(config.action_modes)
        self.chunk_size = int(config.action_chunk)
        self.action_dim = int(config.action_dim)
        outputs = self.modes * self.chunk_size * self.action_dim + (self.modes if self.modes > 1 else 0)
        super().__init__(config, outputs=outputs)

    def chunk_hypotheses(
        self, current_images: torch.Tensor, goal_images: torch.Tensor, state: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Images (B, 3, H, W) in [0, 1] of o_t and o_g, state (B, 4) `agent_pos` -> the candidate action chunks
        (B, action_modes, action_chunk, action_dim) and their scores (B, action_modes) (zeros for a single mode)."""
        if state.ndim != 2 or state.shape[1] != 4:
            raise ValueError(f"the state must be (B, 4) [ee x, y, z, gripper opening], got {tuple(state.shape)}")
        here = state_in_action_units(state.to(current_images.dtype))
        keypoints = self.keypoint_positions(current_images, goal_images).flatten(1)
        out = self.mlp(torch.cat([keypoints, here], 1))
        b, k, c = out.shape[0], self.modes, self.chunk_size
        chunks = out[:, : k * c * self.action_dim].view(b, k, c, self.action_dim)
        offset = torch.zeros_like(chunks)
        offset[..., :3] = here[:, None, None, :3]
        scores = out[:, k * c * self.action_dim :] if k > 1 else out.new_zeros(b, 1)
        return chunks + offset, scores

    def hypotheses(
        self, current_images: torch.Tensor, goal_images: torch.Tensor, state: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The first action of each candidate chunk (B, action_modes, action_dim) and the scores (B, action_modes)."""
        chunks, scores = self.chunk_hypotheses(current_images, goal_images, state)
        return chunks[:, :, 0], scores

    def chunk(self, current_images: torch.Tensor, goal_images: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Images (B, 3, H, W) in [0, 1] of o_t and o_g, state (B, 4) `agent_pos` -> the best-scored chunk of the
        next actions (B, action_chunk, action_dim)."""
        chunks, scores = self.chunk_hypotheses(current_images, goal_images, state)
        return chunks[torch.arange(len(chunks), device=chunks.device), scores.argmax(1)]

    def forward(self, current_images: torch.Tensor, goal_images: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Images (B, 3, H, W) in [0, 1] of o_t and o_g, state (B, 4) `agent_pos` -> action (B, action_dim): the
        first action of the best-scored chunk."""
        return self.chunk(current_images, goal_images, state)[:, 0]

    def loss(
        self, current_images: torch.Tensor, goal_images: torch.Tensor, state: torch.Tensor, target: torch.Tensor
    ) -> torch.Tensor:
        """The BC loss against the executed actions `target`, (B, action_chunk, action_dim) (or (B, action_dim)
        for a chunk of one): MSE for one mode; for several, the relaxed winner-take-all MSE plus the cross-entropy
        of the scores against the winning hypothesis."""
        chunks, scores = self.chunk_hypotheses(current_images, goal_images, state)
        target = target.to(chunks.dtype).reshape(len(chunks), 1, self.chunk_size, self.action_dim)
        errors = ((chunks - target) ** 2).mean((-2, -1))  # (B, K)
        if self.modes == 1:
            return errors.mean()
        winner = errors.argmin(1)
        weights = torch.full_like(errors, self.relaxation / (self.modes - 1))
        weights[torch.arange(len(winner), device=winner.device), winner] = 1.0 - self.relaxation
        return (weights * errors).sum(1).mean() + F.cross_entropy(scores, winner)


class StateKeypointEnsemble(nn.Module):
    """`action_ensemble` keypoint_state heads of one action mode: the mean of their chunks is the ensemble's chunk;
    its BC loss is the mean of the members' losses, so each member trains as it would alone (same batches)."""

    takes_pixels = True
    takes_state = True

    def __init__(self, config):
        super().__init__()  # AffordanceConfig refuses an ensemble of several-mode heads
        self.members = nn.ModuleList(StateKeypointActionHead(config) for _ in range(int(config.action_ensemble)))

    def chunk(self, current_images: torch.Tensor, goal_images: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """The mean of the members' chunks of the next actions (B, action_chunk, action_dim)."""
        return torch.stack([member.chunk(current_images, goal_images, state) for member in self.members]).mean(0)

    def forward(self, current_images: torch.Tensor, goal_images: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """The first action of the mean chunk (B, action_dim)."""
        return self.chunk(current_images, goal_images, state)[:, 0]

    def loss(
        self, current_images: torch.Tensor, goal_images: torch.Tensor, state: torch.Tensor, target: torch.Tensor
    ) -> torch.Tensor:
        """The mean of the members' MSE against the executed actions `target` (B, action_chunk, action_dim)."""
        return torch.stack([member.loss(current_images, goal_images, state, target) for member in self.members]).mean()
