"""`sim`: simulated passive interaction data from the affordhub MuJoCo Panda scene (no download needed).

One work item per episode (`000000`, `000001`, ...); episode i is generated from the seed and i alone
(see `affordhub.sim.simdata`), so workers, limits and resumes give the same data.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

from dataset_builders.base import Episode, Source, SourceError, register_source


@register_source
class SimSource(Source):
    """Scripted pushes, pick-and-places and stacks rendered from the overhead camera at 10 Hz."""

    name = "sim"
    license = "Apache-2.0"
    description = "sim: simulated Franka Panda pushes, lifts and stacks with randomized objects (MuJoCo)"
    citation = ""
    state_names = ("ee_x", "ee_y", "ee_z", "gripper_opening")
    action_names = ("delta_x", "delta_y", "delta_z", "gripper")
    fps = 10
    robot_type = "franka_panda_sim"

    def __init__(self, src: Path, args: argparse.Namespace):
        super().__init__(src, args)
        from affordhub.sim.simdata import BEHAVIOURS, object_pool

        if getattr(args, "episodes", None) is None or args.episodes < 1:
            raise ValueError(f"--episodes must be at least 1, got {getattr(args, 'episodes', None)}")
        objects = [entry for entry in (args.objects or "").split(",") if entry.strip()] or None
        self.pool = object_pool(objects, exclude_eval_objects=bool(args.exclude_eval_objects))
        self.behaviours = tuple(b.strip() for b in (args.behaviours or ",".join(BEHAVIOURS)).split(",") if b.strip())
        unknown = [b for b in self.behaviours if b not in BEHAVIOURS]
        if unknown or not self.behaviours:
            raise ValueError(f"--behaviours: unknown {unknown or 'empty list'}; choose from {', '.join(BEHAVIOURS)}")

    @staticmethod
    def default_src() -> Path:
        """The scene's model folder, recorded as the conversion's SRC."""
        from affordhub.sim.scene import ASSET_DIR

        return ASSET_DIR

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        """Add --episodes, --seed, --objects, --exclude-eval-objects and --behaviours."""
        group = parser.add_argument_group("simulation")
        group.add_argument("--episodes", type=int, required=True, help="number of episodes to generate")
        group.add_argument("--seed", type=int, default=0, help="base seed; episode i uses (seed, i) (default: 0)")
        group.add_argument("--objects", default=None,
                           help="comma-separated shapes (cube,cylinder,bar), colours or colour_shape pairs to draw "
                                "objects from (default: all)")
        group.add_argument("--exclude-eval-objects", action="store_true",
                           help="leave out the objects of the evaluation scenes (red and blue cubes)")
        group.add_argument("--behaviours", default=None,
                           help="comma-separated subset of push,pick_place,stack (default: all three)")

    def list_items(self) -> list[str]:
        """One item per episode index."""
        return [f"{index:06d}" for index in range(self.args.episodes)]

    def read_item(self, item: str) -> Iterator[Episode]:
        """Simulate the episode; an unstable simulation becomes a SourceError (the writer skips it)."""
        from affordhub.sim.simdata import UnstableEpisodeError, simulate_episode

        index = int(item)
        try:
            episode = simulate_episode(self.args.seed, index, int(getattr(self.args, "size", 64)), self.pool,
                                       self.behaviours)
        except UnstableEpisodeError as error:
            raise SourceError(f"sim episode {item} (seed {self.args.seed})", str(error)) from error
        yield Episode(
            key=f"sim-{self.args.seed}-{item}",
            frames=episode.frames,
            fps=float(self.fps),
            task=episode.task,
            state=episode.state,
            action=episode.action,
            metadata=episode.metadata,
        )
