"""`sim`: simulated passive interaction data from the affordhub MuJoCo Panda scene (no download needed).

One work item per episode (`000000`, `000001`, ...); episode i is generated from the seed and i alone
(see `affordhub.sim.simdata`), so workers, limits and resumes give the same data.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from affordhub.sim.registry import TASK_NAMES
from affordhub.utils.options import option
from dataset_builders.base import Episode, Source, SourceError, register_source
from dataset_builders.conversion import ConversionReport, ConvertOptions
from dataset_builders.writer import convert


@dataclass(frozen=True)
class SimOptions:
    """Options of the simulated source (`affordhub simdata`); `objects` and `behaviours` are comma-separated."""

    episodes: int = option(help="number of episodes to generate (at most 1000000)", low=1, high=10**6)
    seed: int = option(0, "base seed; episode i uses (seed, i) (default: 0)")
    objects: str | None = option(
        None,
        "comma-separated shapes (cube,cylinder,bar), colours or colour_shape pairs to draw objects from (default: all)",
    )
    exclude_eval_objects: bool = option(False, "leave out the objects of the evaluation scenes (red and blue cubes)")
    behaviours: str | None = option(None, f"comma-separated subset of {','.join(TASK_NAMES)} (default: all of them)")


@register_source
class SimSource(Source):
    """Scripted pushes, pick-and-places and stacks rendered from the overhead camera at 10 Hz.

    `image_size` is the side the episodes are rendered at: the conversion's `--size` (rendering at the output
    size needs no resizing).
    """

    name = "sim"
    license = "Apache-2.0"
    description = "sim: simulated Franka Panda pushes, lifts and stacks with randomized objects (MuJoCo)"
    citation = ""
    state_names = ("ee_x", "ee_y", "ee_z", "gripper_opening")
    action_names = ("delta_x", "delta_y", "delta_z", "gripper")
    fps = 10
    robot_type = "franka_panda_sim"
    options_class = SimOptions

    def __init__(self, src: Path, options: SimOptions, image_size: int = 64):
        super().__init__(src, options)
        from affordhub.sim.simdata import object_pool

        objects = [entry for entry in (options.objects or "").split(",") if entry.strip()] or None
        self.pool = object_pool(objects, exclude_eval_objects=options.exclude_eval_objects)
        self.behaviours = tuple(b.strip() for b in (options.behaviours or ",".join(TASK_NAMES)).split(",") if b.strip())
        unknown = [b for b in self.behaviours if b not in TASK_NAMES]
        if unknown or not self.behaviours:
            raise ValueError(f"--behaviours: unknown {unknown or 'empty list'}; choose from {', '.join(TASK_NAMES)}")
        self.image_size = int(image_size)

    @staticmethod
    def default_src() -> Path:
        """The scene's model folder, recorded as the conversion's SRC."""
        from affordhub.sim.scene import ASSET_DIR

        return ASSET_DIR

    def list_items(self) -> list[str]:
        """One item per episode index."""
        return [f"{index:06d}" for index in range(self.options.episodes)]

    def read_item(self, item: str) -> Iterator[Episode]:
        """Simulate the episode; an unstable simulation becomes a SourceError (the writer skips it)."""
        from affordhub.sim.simdata import UnstableEpisodeError, simulate_episode

        index = int(item)
        try:
            episode = simulate_episode(self.options.seed, index, self.image_size, self.pool, self.behaviours)
        except UnstableEpisodeError as error:
            raise SourceError(f"sim episode {item} (seed {self.options.seed})", str(error)) from error
        yield Episode(
            key=f"sim-{self.options.seed}-{item}",
            frames=episode.frames,
            fps=float(self.fps),
            task=episode.task,
            state=episode.state,
            action=episode.action,
            metadata=episode.metadata,
        )


def generate(
    out: str | Path,
    episodes: int,
    seed: int = 0,
    exclude_eval_objects: bool = True,
    workers: int = 1,
    progress: bool = True,
    objects: list[str] | None = None,
    behaviours: tuple[str, ...] = TASK_NAMES,
    size: int = 64,
    resume: bool = False,
    overwrite: bool = False,
    image_format: str = "video",
    repo_id: str | None = None,
) -> ConversionReport:
    """Write `episodes` simulated episodes as a LeRobot v3 dataset at `out`; returns the ConversionReport.

    Same schema as the dataset builders (`observation.image`, `observation.state`, `action`, `task`), written
    by the shared writer (parallel workers, resume, report in `out/meta/conversion_report.json`).
    """
    options = SimOptions(
        episodes=episodes,
        seed=seed,
        objects=",".join(objects) if objects else None,
        exclude_eval_objects=exclude_eval_objects,
        behaviours=",".join(behaviours),
    )
    source = SimSource(SimSource.default_src(), options, image_size=size)
    convert_options = ConvertOptions(
        repo_id=repo_id,
        size=size,
        workers=workers,
        resume=resume,
        overwrite=overwrite,
        progress=progress,
        image_format=image_format,
    )
    return convert(source, Path(out), convert_options)
