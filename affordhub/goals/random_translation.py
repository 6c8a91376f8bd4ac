"""The `random translation` control: a written goal sampler that moves one object of the scene uniformly at random.

It is what a move prior reduces to when it learns nothing about where objects go: for each goal it picks one
object of the input uniformly, then a displacement uniformly among the whole-pixel offsets of at most
`radius` pixels each way (half the image side by default, the reach of the move prior of the `small` recipe:
8 cells of 4 px at 64 px) that keep the object inside the image, and paints it there rigidly, its old
place filled with the table's colour. It learns nothing and needs no weights.

It reads the simulator's scenes only: an object is a connected blob of one of the palette colours that the
simulator renders (`affordhub.metrics.segmentation.rendered_palette`), grown by one pixel into the pixels that
differ from the table (its shaded rim), and the table is the image's median colour. Load it with
`load_goal_sampler("written:random-translation")` (`affordhub metrics --model random=written:random-translation`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from affordhub.utils.generators import per_image_generators

TABLE_DISTANCE = 0.12  # a pixel differs from the table when a channel is this far from its colour (0-1 scale)
MIN_OBJECT_PIXELS = 4


class RandomTranslationSampler:
    """Moves one object of each input uniformly by at most `radius` px each way (default: half the side)."""

    type = "random_translation"

    def __init__(self, image_size: int = 64, radius: int | None = None):
        self.image_size = image_size
        self.radius = image_size // 2 if radius is None else radius
        self.device = torch.device("cpu")

    def to(self, device) -> RandomTranslationSampler:
        """A written sampler runs on the CPU wherever its caller's tensors are; returns itself."""
        return self

    def eval(self) -> RandomTranslationSampler:
        """No training mode: returns itself."""
        return self

    def object_masks(self, image: np.ndarray) -> list[np.ndarray]:
        """The (H, W) bool masks of the objects in an (H, W, 3) uint8 image, largest first."""
        import cv2

        from affordhub.metrics.segmentation import rendered_palette, segment

        labels = segment(image, rendered_palette(image.shape[0]))
        table = np.median(image.reshape(-1, 3), 0)
        off_table = (np.abs(image.astype(float) - table).max(-1) / 255) > TABLE_DISTANCE
        masks = []
        for index in np.unique(labels[labels >= 0]):
            count, components = cv2.connectedComponents((labels == index).astype(np.uint8), connectivity=8)
            for component in range(1, count):
                core = components == component
                if core.sum() >= MIN_OBJECT_PIXELS:
                    rim = cv2.dilate(core.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & off_table
                    masks.append(core | rim)
        return sorted(masks, key=lambda mask: -int(mask.sum()))

    def translate(self, image: np.ndarray, generator: torch.Generator | None) -> np.ndarray:
        """One goal of an (H, W, 3) uint8 image: one object moved uniformly (the image itself when it has none)."""
        masks = self.object_masks(image)
        if not masks:
            return image.copy()
        mask = masks[int(torch.randint(len(masks), (1,), generator=generator))]
        rows, cols = np.nonzero(mask)
        height, width = mask.shape
        dy = _uniform_int(max(-self.radius, -rows.min()), min(self.radius, height - 1 - rows.max()), generator)
        dx = _uniform_int(max(-self.radius, -cols.min()), min(self.radius, width - 1 - cols.max()), generator)
        goal = image.copy()
        goal[mask] = np.median(image.reshape(-1, 3), 0).astype(np.uint8)
        goal[rows + dy, cols + dx] = image[rows, cols]
        return goal

    @torch.no_grad()
    def sample_goals(
        self,
        images: torch.Tensor,
        num_samples: int = 8,
        temperature: float = 1.0,
        generator: torch.Generator | Sequence[torch.Generator] | None = None,
        **unused_filtering,
    ) -> torch.Tensor:
        """Goals (B, N, 3, H, W) in [0, 1] for images (B, 3, H, W) in [0, 1]; `temperature` and the learned
        samplers' filtering options (top-k, top-p, copy bias) do not apply and are ignored."""
        from affordhub.utils.images import to_float, to_uint8

        if num_samples < 1:
            raise ValueError(f"num_samples must be >= 1, got {num_samples}")
        generators = per_image_generators(generator, len(images)) or [generator] * len(images)
        scenes = to_uint8(images.detach().float().cpu())
        goals = [
            np.stack([self.translate(scene, stream) for _ in range(num_samples)])
            for scene, stream in zip(scenes, generators)
        ]
        return to_float(np.stack(goals)).to(images.device)


def _uniform_int(low: int, high: int, generator: torch.Generator | None) -> int:
    """An integer drawn uniformly from [low, high] (both included)."""
    return low + int(torch.randint(high - low + 1, (1,), generator=generator))
