"""Shift augmentation for relabelled BC on pixels: the scene moved on the table, images and targets together.

The overhead camera looks straight down (image up = +x, image left = +y; `affordhub.sim.scene`), so shifting an
image by (rows, cols) pixels shows the same scene translated on the table by (-rows, -cols) times the metres one
pixel covers. Position-mode actions are absolute end-effector targets, so the demonstration that goes with the
shifted images is the executed one translated by the same amount, and so is the hand's recorded position. A
batch's o_t and o_g move together by one random shift per tuple: the policy sees each push with its objects, hand
and goal elsewhere on the table, which is the generalisation that BC on a few thousand exploration images lacks
(docs/exploration.md). Not the paper's (its head is trained without augmentation).

The robot's base moves with the image too, and the metres per pixel are taken at an object's top (`OBJECT_TOP`):
for shifts of a few pixels both are small approximations (a hand 14 cm higher is 3 % nearer the camera). The
edges are filled by repeating the border pixels (the table).
"""

from __future__ import annotations

import torch

from affordhub.exploration.waypoints import OBJECT_TOP


def shift_images(images: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor) -> torch.Tensor:
    """(B, C, H, W) images, each moved down by `rows[b]` and right by `cols[b]` pixels ((B,) int64, negative: up /
    left), the uncovered border filled with the nearest edge pixel."""
    b, _, h, w = images.shape
    row_index = (torch.arange(h, device=images.device)[None] - rows[:, None]).clamp(0, h - 1)  # (B, H)
    col_index = (torch.arange(w, device=images.device)[None] - cols[:, None]).clamp(0, w - 1)  # (B, W)
    batch = torch.arange(b, device=images.device)[:, None, None]
    return images[batch, :, row_index[:, :, None], col_index[:, None, :]].permute(0, 3, 1, 2).contiguous()


def table_shift(rows: torch.Tensor, cols: torch.Tensor, image_size: int) -> torch.Tensor:
    """The table-plane translation (B, 2) in metres, (dx, dy), that image shifts of (rows, cols) pixels show."""
    from affordhub.metrics.segmentation import metres_per_pixel

    metres = metres_per_pixel(image_size, OBJECT_TOP)
    return torch.stack([-rows, -cols], 1).to(torch.float32) * metres


def shift_scene(
    current: torch.Tensor,
    goal: torch.Tensor,
    state: torch.Tensor,
    target: torch.Tensor,
    max_shift: int,
    generator: torch.Generator,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """One relabelled batch translated on the table: o_t and o_g (B, 3, S, S) shifted by the same random
    (rows, cols) in [-max_shift, max_shift] per tuple, the state (B, 4) `agent_pos` (m) and the position-mode
    targets (B, k, 4) in action units moved by the table distance that shift covers (z and the gripper unchanged)."""
    from affordhub.sim.scene import POSITION_BOX_HIGH, POSITION_BOX_LOW

    shifts = torch.randint(-max_shift, max_shift + 1, (len(current), 2), generator=generator)
    rows, cols = shifts[:, 0], shifts[:, 1]
    metres = table_shift(rows, cols, current.shape[-1]).to(target.dtype)
    box = torch.as_tensor(POSITION_BOX_HIGH[:2] - POSITION_BOX_LOW[:2], dtype=target.dtype)
    state = state.clone()
    state[:, :2] += metres.to(state.dtype)
    target = target.clone()
    target[..., :2] += (2.0 * metres / box)[:, None, :]  # metres -> action units (the box maps onto [-1, 1])
    return shift_images(current, rows, cols), shift_images(goal, rows, cols), state, target
