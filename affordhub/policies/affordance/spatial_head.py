"""Spatial action maps: a goal-conditioned Transporter-style head that plans one primitive at a time.

Not the paper's head (that is `ActionHead`, an MLP on VQ code vectors); an option beside it
(`AffordanceConfig.action_head_type = "spatial"`). An action is a *primitive*: "move the thing at pixel p to
pixel q", either by a push or by a pick-and-place (put down on the table, or one object high: a stack). Pixels are
those of the 64x64 overhead image; a fixed camera calibration (`CameraCalibration`, the camera's pose and field of
view, as a real robot has) maps them onto the table. No object state is read anywhere.

The network (Zeng et al. 2020, "Transporter Networks"; goal-conditioned as in Seita et al. 2021):
- a small fully convolutional U-Net over o_t, o_g and o_g - o_t stacked (no coordinate channels, so it stays
  translation equivariant) gives per-pixel features;
- the pick head is a 1x1 convolution to two logit maps, one per primitive kind (push, pick-and-place): one softmax
  over kind x pixel chooses the kind and the start pixel p;
- the place head is the Transporter's cross-correlation: the key features at p are correlated with three query
  maps (push end, put down on the table, put down one object high); one softmax over
  the kind's maps x pixel chooses the end pixel q (and, for a pick, the height).
Both are trained by cross-entropy against the executed primitive's pixels (`loss`), with hindsight-relabelled goals
(`affordhub.exploration.spatial`).

The primitive runs as `PRIMITIVE_STEPS` position-mode actions (`primitive_waypoints`): the policy's
`select_action` plans one primitive from the current observation and executes its waypoints open loop, so
`affordhub eval`, `lerobot-eval` and `from_pretrained` run it as any position-mode policy. Every primitive ends
with the arm retreated towards the robot, so the next observation shows the scene, as the goal images do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

PUSH, PICK = 0, 1  # primitive kinds: the pick head's channels
KINDS = ("push", "pick")
PLACE_MAPS = 3  # place head channels: push end, put down on the table, put down one object high
KEY_CHANNELS = 4  # per-pixel channels of the place module's keys and queries
FOLD = 2  # the U-Net sees the images folded 2x2 into channels
PRIMITIVE_STEPS = 9  # position-mode actions per primitive
# Heights of the primitives (m, end-effector pad centre): a fixed property of the table and the objects' size class.
HOVER_Z = 0.10
PUSH_Z = 0.02
GRASP_Z = 0.025  # a 4 cm object's centre + 5 mm
CARRY_Z = 0.12
PLACE_Z = (0.029, 0.069)  # put down on the table / on top of a 4 cm object, each with a 4 mm drop
RETREAT_POINT = (0.37, 0.0, 0.18)  # near the robot, high: out of the way of the overhead view
PUSH_BEHIND = 0.05  # m: a push starts this far behind the start point, along the push direction
PUSH_SHORT = 0.03  # m: and ends this far short of the end point (the finger's side of a pushed object)
CLOSED, OPEN = 1.0, -1.0


@dataclass(frozen=True)
class CameraCalibration:
    """A straight-down pinhole camera: its position (m), vertical field of view (degrees) and image orientation.

    The defaults are the simulator's `overhead` camera (`affordhub.sim.scene`: at (0.56, 0, 1.2), fovy 22 degrees,
    image right = world -y, image up = world +x; a test checks them against the compiled model). Pixels map onto
    the horizontal plane at `plane_z` (the middle of a 4 cm object).
    """

    position: tuple[float, float, float] = (0.56, 0.0, 1.2)
    fovy_degrees: float = 22.0
    plane_z: float = 0.02

    def focal_px(self, size: int) -> float:
        """The focal length in pixels of a `size` x `size` image."""
        return (size / 2) / np.tan(np.radians(self.fovy_degrees) / 2)

    def pixel_to_table(self, rows, cols, size: int) -> np.ndarray:
        """(..., 2) table x, y (m) of pixel centres (row, col) of a `size` image."""
        depth = self.position[2] - self.plane_z
        scale = depth / self.focal_px(size)
        right = np.asarray(cols, float) + 0.5 - size / 2
        up = size / 2 - (np.asarray(rows, float) + 0.5)
        return np.stack([self.position[0] + up * scale, self.position[1] - right * scale], -1)

    def table_to_pixel(self, xy, size: int) -> np.ndarray:
        """(..., 2) (row, col) in pixel units (fractional) of table points `xy` (..., 2)."""
        xy = np.asarray(xy, float)
        depth = self.position[2] - self.plane_z
        scale = self.focal_px(size) / depth
        up = (xy[..., 0] - self.position[0]) * scale
        right = -(xy[..., 1] - self.position[1]) * scale
        return np.stack([size / 2 - up - 0.5, right + size / 2 - 0.5], -1)


OVERHEAD = CameraCalibration()


@dataclass
class Primitives:
    """A batch of primitives: kind (B,) 0 push / 1 pick, pick and place pixels (B, 2) (row, col), level (B,) 0 on
    the table / 1 one object high (pushes: 0)."""

    kind: torch.Tensor
    pick: torch.Tensor
    place: torch.Tensor
    level: torch.Tensor

    def __len__(self) -> int:
        return len(self.kind)

    def row(self, index: int) -> dict:
        """Primitive `index` as JSON-ready values."""
        return {
            "kind": KINDS[int(self.kind[index])],
            "pick": [int(v) for v in self.pick[index]],
            "place": [int(v) for v in self.place[index]],
            "level": int(self.level[index]),
        }

    @classmethod
    def from_rows(cls, rows: list[dict]) -> Primitives:
        """The inverse of `row`, for a list of rows."""
        return cls(
            torch.tensor([KINDS.index(r["kind"]) for r in rows], dtype=torch.int64),
            torch.tensor([r["pick"] for r in rows], dtype=torch.int64).view(-1, 2),
            torch.tensor([r["place"] for r in rows], dtype=torch.int64).view(-1, 2),
            torch.tensor([r["level"] for r in rows], dtype=torch.int64),
        )

    def place_channel(self) -> torch.Tensor:
        """(B,) the place head channel each primitive's end pixel was chosen in."""
        return torch.where(self.kind == PUSH, 0, 1 + self.level)


def primitive_waypoints(
    kind: int, pick: np.ndarray, place: np.ndarray, level: int, size: int, calibration: CameraCalibration = OVERHEAD
) -> np.ndarray:
    """(PRIMITIVE_STEPS, 4) position-mode actions in [-1, 1] that execute one primitive (pixels (row, col))."""
    from affordhub.sim.scene import position_action  # the simulator's position box, only when acting

    start, end = calibration.pixel_to_table(*np.asarray([pick, place], float).T, size)
    retreat = np.array(RETREAT_POINT)
    if kind == PUSH:
        offset = end - start
        length = float(np.linalg.norm(offset))
        direction = offset / length if length > 1e-6 else np.array([1.0, 0.0])
        first, last = start - PUSH_BEHIND * direction, end - PUSH_SHORT * direction
        line = [first + k / 4 * (last - first) for k in range(1, 5)]
        points = [(*first, HOVER_Z), (*first, PUSH_Z), *[(*p, PUSH_Z) for p in line], (*last, HOVER_Z), retreat]
        points.append(retreat)
        grippers = [CLOSED] * PRIMITIVE_STEPS
    else:
        place_z = PLACE_Z[int(level)]
        points = [
            (*start, HOVER_Z),
            (*start, GRASP_Z),
            (*start, GRASP_Z),
            (*start, CARRY_Z),
            (*end, CARRY_Z),
            (*end, place_z),
            (*end, place_z),
            (*end, CARRY_Z),
            retreat,
        ]
        grippers = [OPEN, OPEN, CLOSED, CLOSED, CLOSED, CLOSED, OPEN, OPEN, OPEN]
    actions = np.array([[*position_action(np.asarray(p, float)), g] for p, g in zip(points, grippers)])
    return actions.astype(np.float32)


def _block(channels_in: int, channels_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(channels_in, channels_out, 3, stride=stride, padding=1),
        nn.ReLU(),
        nn.Conv2d(channels_out, channels_out, 3, padding=1),
        nn.ReLU(),
    )


class SpatialActionHead(nn.Module):
    """Pick and place heatmaps over o_t and o_g; acting plans one primitive (see the module docstring).

    The U-Net runs at half resolution on the images folded 2x2 into channels (pixel unshuffle: small convolutions
    at full resolution are slow on a CPU), `config.action_conv_channels` wide there (twice that at 1/4 and 1/8);
    1x1 convolutions unfold its features back to one logit per pixel (pixel shuffle) for the pick maps and to
    `KEY_CHANNELS` per pixel for the place module's keys and queries.
    """

    takes_pixels = True
    takes_state = True  # `chunk`'s signature; the primitive does not depend on the state
    plans_primitives = True

    def __init__(self, config):
        super().__init__()
        width = int(config.action_conv_channels)
        self.image_size = int(config.image_size)
        self.down0 = _block(9 * FOLD * FOLD, width)
        self.down1 = _block(width, 2 * width, stride=2)
        self.down2 = _block(2 * width, 2 * width, stride=2)
        self.up1 = _block(4 * width, 2 * width)
        self.up0 = _block(3 * width, width)
        self.pick_logits = nn.Conv2d(width, len(KINDS) * FOLD * FOLD, 1)
        self.key = nn.Conv2d(width, KEY_CHANNELS * FOLD * FOLD, 1)
        self.query = nn.Conv2d(width, PLACE_MAPS * KEY_CHANNELS * FOLD * FOLD, 1)

    def features(self, current_images: torch.Tensor, goal_images: torch.Tensor) -> torch.Tensor:
        """(B, width, S/2, S/2) features of o_t and o_g (B, 3, S, S) in [0, 1]."""
        x = torch.cat([current_images, goal_images, goal_images - current_images], 1)
        f0 = self.down0(F.pixel_unshuffle(x, FOLD))
        f1 = self.down1(f0)
        f2 = self.down2(f1)
        u1 = self.up1(torch.cat([F.interpolate(f2, size=f1.shape[-2:], mode="nearest"), f1], 1))
        return self.up0(torch.cat([F.interpolate(u1, size=f0.shape[-2:], mode="nearest"), f0], 1))

    def pick_map(self, features: torch.Tensor) -> torch.Tensor:
        """(B, 2, S, S) logits over primitive kind x start pixel."""
        return F.pixel_shuffle(self.pick_logits(features), FOLD)

    def place_map(self, features: torch.Tensor, pick: torch.Tensor) -> torch.Tensor:
        """(B, PLACE_MAPS, S, S) logits of the end pixel, given the start pixels `pick` (B, 2): the key at each
        start pixel correlated with the query maps (Transporter's place module; the key's crop is one pixel, whose
        features already see the object around it)."""
        keys = F.pixel_shuffle(self.key(features), FOLD)  # (B, KEY_CHANNELS, S, S)
        query = F.pixel_shuffle(self.query(features), FOLD)  # (B, PLACE_MAPS * KEY_CHANNELS, S, S)
        b, channels, h, w = keys.shape
        kernels = keys[torch.arange(b), :, pick[:, 0].clamp(0, h - 1), pick[:, 1].clamp(0, w - 1)]  # (B, C)
        logits = torch.einsum("bmchw,bc->bmhw", query.view(b, PLACE_MAPS, channels, h, w), kernels)
        return logits / channels**0.5

    @staticmethod
    def place_mask(kind: torch.Tensor) -> torch.Tensor:
        """(B, PLACE_MAPS) which place maps a primitive of `kind` chooses among (push: its end; pick: the heights)."""
        push = (kind == PUSH)[:, None]
        channel = torch.arange(PLACE_MAPS)[None]
        return torch.where(push, channel == 0, channel > 0)

    def plan(
        self,
        current_images: torch.Tensor,
        goal_images: torch.Tensor,
        temperature: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> Primitives:
        """One primitive per batch row: the heatmaps' argmax (`temperature` 0) or a sample from their softmax at
        `temperature` (exploration)."""
        features = self.features(current_images, goal_images)
        pick_logits = self.pick_map(features)
        h, w = pick_logits.shape[-2:]
        first = _choose(pick_logits.flatten(1), temperature, generator)
        kind, pixel = first // (h * w), first % (h * w)
        pick = torch.stack([pixel // w, pixel % w], 1)
        place_logits = self.place_map(features, pick)
        place_logits = place_logits.masked_fill(~self.place_mask(kind)[:, :, None, None], float("-inf"))
        second = _choose(place_logits.flatten(1), temperature, generator)
        channel, pixel = second // (h * w), second % (h * w)
        level = torch.where(kind == PUSH, 0, channel - 1)
        return Primitives(kind, pick, torch.stack([pixel // w, pixel % w], 1), level)

    def loss(self, current_images: torch.Tensor, goal_images: torch.Tensor, labels: Primitives) -> dict:
        """Cross-entropy of the executed primitives' kind x start pixel and (teacher-forced) end pixel x map;
        returns {"loss", "pick_loss", "place_loss"}."""
        features = self.features(current_images, goal_images)
        pick_logits = self.pick_map(features)
        h, w = pick_logits.shape[-2:]
        pick_target = labels.kind * h * w + labels.pick[:, 0] * w + labels.pick[:, 1]
        pick_loss = F.cross_entropy(pick_logits.flatten(1), pick_target)
        place_logits = self.place_map(features, labels.pick)
        place_logits = place_logits.masked_fill(~self.place_mask(labels.kind)[:, :, None, None], float("-inf"))
        place_target = labels.place_channel() * h * w + labels.place[:, 0] * w + labels.place[:, 1]
        place_loss = F.cross_entropy(place_logits.flatten(1), place_target)
        return {"loss": pick_loss + place_loss, "pick_loss": pick_loss, "place_loss": place_loss}

    def chunk(self, current_images: torch.Tensor, goal_images: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """(B, PRIMITIVE_STEPS, 4) the waypoints of the argmax primitive for each row (`state` is not needed)."""
        plan = self.plan(current_images, goal_images)
        return waypoint_tensor(plan, self.image_size).to(current_images.dtype)

    def forward(self, current_images: torch.Tensor, goal_images: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """The first action of `chunk`."""
        return self.chunk(current_images, goal_images, state)[:, 0]


def waypoint_tensor(plan: Primitives, size: int) -> torch.Tensor:
    """(B, PRIMITIVE_STEPS, 4) float32 waypoints of every primitive of `plan`."""
    rows = [
        primitive_waypoints(int(k), p.numpy(), q.numpy(), int(lv), size)
        for k, p, q, lv in zip(plan.kind, plan.pick, plan.place, plan.level)
    ]
    return torch.from_numpy(np.stack(rows))


def _choose(logits: torch.Tensor, temperature: float, generator: torch.Generator | None) -> torch.Tensor:
    """(B,) the argmax of each row, or a draw from softmax(logits / temperature)."""
    if temperature <= 0:
        return logits.argmax(1)
    probabilities = torch.softmax(logits / temperature, 1)
    return torch.multinomial(probabilities, 1, generator=generator)[:, 0]
