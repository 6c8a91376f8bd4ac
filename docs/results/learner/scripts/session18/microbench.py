"""Session 18: the micro-timings behind the exploration-step speed-ups, one process, one thread.

    MUJOCO_GL=egl PYTHONPATH=. python docs/results/learner/scripts/session18/microbench.py MODEL

MODEL: an affordance policy folder (the session used the demo's prior, demo_out/runs/prior/policy). Prints
`segment` against the per-pixel rule it replaced (and checks they agree), torch's against numpy's argmin on a
(256, 1024) distance matrix, and the encoder's ms per frame at batch 1, 2, 4, 8 and 16.
"""

import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
import numpy as np
import torch

from affordhub.exploration.rollout import episode_rng
from affordhub.exploration.world import ExplorationWorld, draw_scene
from affordhub.metrics.segmentation import COLOR_TOLERANCE, rendered_palette, segment
from affordhub.policies.affordance import AffordancePolicy

torch.set_num_threads(1)


def per_pixel_segment(image, palette):
    """The rule `segment` applied before session 18: every pixel's distance to every palette entry."""
    pixels = np.asarray(image, float).reshape(-1, 3)
    entries = np.vstack([palette.colors, palette.background])
    distances = np.linalg.norm(pixels[:, None, :] - entries[None], axis=-1)
    nearest = distances.argmin(1)
    labels = np.where((nearest < len(palette.names)) & (distances.min(1) <= COLOR_TOLERANCE), nearest, -1)
    return labels.reshape(image.shape[:2])


def ms_per_call(function, calls: int) -> float:
    function()
    started = time.perf_counter()
    for _ in range(calls):
        function()
    return (time.perf_counter() - started) / calls * 1e3


world = ExplorationWorld(64)
frames = []
for index in range(20):
    frames.append(world.reset(draw_scene(episode_rng(0, index, 0))))
    for _ in range(3):
        frames.append(world.step(np.random.default_rng(index).uniform(-1, 1, 4)))
palette = rendered_palette(64)
assert all(np.array_equal(segment(f, palette), per_pixel_segment(f, palette)) for f in frames)
old = ms_per_call(lambda: [per_pixel_segment(f, palette) for f in frames], 3) / len(frames)
new = ms_per_call(lambda: [segment(f, palette) for f in frames], 3) / len(frames)
print(f"segment, {len(frames)} exploration frames: per pixel {old:.2f} ms, per distinct colour {new:.2f} ms")

distances = torch.randn(256, 1024)
print(
    f"argmin over (256, 1024): torch {ms_per_call(lambda: distances.argmin(1), 500):.3f} ms, "
    f"numpy {ms_per_call(lambda: distances.numpy().argmin(1), 500):.3f} ms"
)

policy = AffordancePolicy.from_pretrained(sys.argv[1])
images = torch.rand(16, 3, 64, 64)
for batch in (1, 2, 4, 8, 16):
    total = ms_per_call(lambda b=batch: [policy.encode(images[i : i + b]) for i in range(0, 16, b)], 10)
    print(f"encode at batch {batch:2d}: {total / 16:.2f} ms a frame")
