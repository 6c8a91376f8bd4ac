"""Reading objects back from a 64×64 overhead image by colour, against the simulator's rendered palette.

The table-top scene draws every object in one of seven saturated colours (`affordhub.sim.scene.COLORS`) on a
brown table, with a grey arm. `rendered_palette()` renders one object of each colour and measures the colour
the camera actually sees (lighting changes it); `segment()` gives every pixel the nearest palette entry, or
none when it is far from all of them; `find_objects()` groups the pixels of each object colour into connected
blobs with their area and centroid. Centroids convert to table-plane metres with `METRES_PER_PIXEL`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from affordhub.sim.scene import COLORS

# The overhead camera (1.2 m above the table, fovy 22°) seen at the top face of a 4 cm object, per 64 px.
CAMERA_HEIGHT = 1.2
CAMERA_FOVY_DEG = 22.0
TYPICAL_TOP_HEIGHT = 0.04
COLOR_TOLERANCE = 70.0  # RGB distance (0-255) within which a pixel may take a palette colour
GREYS = np.array([[v, v, v] for v in (20, 60, 100, 140, 180, 220, 250)], float)  # the arm, shaded


def metres_per_pixel(image_size: int = 64, height: float = TYPICAL_TOP_HEIGHT) -> float:
    """Table-plane metres covered by one pixel of the overhead camera at `height` above the table."""
    return 2 * (CAMERA_HEIGHT - height) * math.tan(math.radians(CAMERA_FOVY_DEG / 2)) / image_size


METRES_PER_PIXEL = metres_per_pixel()


@dataclass(frozen=True)
class Palette:
    """Rendered colours: one per object colour name, plus the background (table, greys of the arm)."""

    names: tuple[str, ...]
    colors: np.ndarray  # (K, 3) float RGB 0-255, the object colours in `names` order
    background: np.ndarray  # (M, 3) float RGB

    def color_of(self, name: str) -> np.ndarray:
        """The rendered RGB of object colour `name`."""
        return self.colors[self.names.index(name)]


@dataclass(frozen=True)
class Blob:
    """A connected region of one object colour: pixel count and centroid (row, column)."""

    color: str
    area: int
    centroid: tuple[float, float]

    def distance_m(self, other: Blob, image_size: int = 64) -> float:
        """Table-plane distance between the two centroids in metres."""
        rows = self.centroid[0] - other.centroid[0]
        cols = self.centroid[1] - other.centroid[1]
        return math.hypot(rows, cols) * metres_per_pixel(image_size)


@functools.lru_cache(maxsize=4)
def rendered_palette(image_size: int = 64) -> Palette:
    """Measure how the overhead camera renders each object colour and the table (median of the top faces).

    Renders one cube of every colour of `COLORS` on a grid in the object area with the arm retreated, and uses
    MuJoCo's segmentation rendering to know which pixels belong to which object.
    """
    from affordhub.sim.rendering import make_renderer, mujoco
    from affordhub.sim.scene import ObjectSpec, TableTopSim

    names = tuple(COLORS)
    objects = [ObjectSpec("cube", name) for name in names]
    sim = TableTopSim(objects, max_render_size=(image_size, image_size))
    try:
        grid = [(x, y) for x in (0.45, 0.53, 0.61) for y in (-0.12, -0.04, 0.04, 0.12)][: len(objects)]
        positions = np.array([(x, y, 0.02) for x, y in grid])
        data = sim.configuration_data(positions, np.zeros(len(objects)), None, 0.08)
        image = sim.render("overhead", image_size, image_size, data=data).astype(float)
        renderer = make_renderer(sim.model, image_size, image_size)
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera="overhead")
        labels = renderer.render()
        renderer.close()
        is_geom = labels[..., 1] == mujoco.mjtObj.mjOBJ_GEOM
        colors = np.array([np.median(image[is_geom & (labels[..., 0] == g)], axis=0) for g in sim.object_geoms])
        table = np.median(image[is_geom & (labels[..., 0] == sim.model.geom("table").id)], axis=0)
    finally:
        sim.close()
    return Palette(names=names, colors=colors, background=np.vstack([table[None], GREYS]))


def segment(image: np.ndarray, palette: Palette, tolerance: float = COLOR_TOLERANCE) -> np.ndarray:
    """Label each pixel of an (H, W, 3) uint8 image: index into `palette.names`, or -1 (background / no colour).

    A pixel takes an object colour when that colour is the nearest of all palette entries (background
    included) and within `tolerance` of it.
    """
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[-1] != 3:
        raise ValueError(f"segment takes an (H, W, 3) uint8 image, got {image.dtype} {image.shape}")
    # A rendered frame has a few hundred distinct colours among its 4,096 pixels: label each colour once.
    packed = image.reshape(-1, 3).astype(np.int64) @ np.array([1 << 16, 1 << 8, 1])
    colours, pixel_colour = np.unique(packed, return_inverse=True)
    channels = np.stack([colours >> 16, (colours >> 8) & 255, colours & 255], axis=1).astype(float)
    entries = np.vstack([palette.colors, palette.background])
    distances = np.linalg.norm(channels[:, None, :] - entries[None], axis=-1)
    nearest = distances.argmin(1)
    labels = np.where((nearest < len(palette.names)) & (distances.min(1) <= tolerance), nearest, -1)
    return labels[pixel_colour].reshape(image.shape[:2])


def find_objects(image: np.ndarray, palette: Palette, min_pixels: int = 4) -> list[Blob]:
    """The blobs of every object colour in an (H, W, 3) uint8 image, largest first (8-connected, ≥ min_pixels)."""
    import cv2

    labels = segment(image, palette)
    blobs = []
    for index, name in enumerate(palette.names):
        mask = (labels == index).astype(np.uint8)
        if not mask.any():
            continue
        count, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for component in range(1, count):
            area = int(stats[component, cv2.CC_STAT_AREA])
            if area >= min_pixels:
                col, row = centroids[component]
                blobs.append(Blob(name, area, (float(row), float(col))))
    return sorted(blobs, key=lambda b: -b.area)
