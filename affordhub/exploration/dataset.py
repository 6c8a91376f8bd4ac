"""Exploration episodes as a LeRobot v3 dataset, written by the shared writer (`dataset_builders.writer`).

    export_dataset("runs/explore_ours")    # -> runs/explore_ours/dataset; LeRobotDataset("local/x", root=...) opens it

Per frame: `observation.image` (o_1 .. o_T, then the final frame after the arm's retreat), `observation.state`
(end effector x, y, z, gripper opening), `action` (the executed position-mode action; the final frame, reached by
the retreat and not by a policy action, holds zeros), and `observation.goal_image` (the goal the explorer pursued
in that episode, the same on every frame; o_1 for explorers without goals). `meta/provenance.jsonl` has one line
per episode: method, goal sampler (type, source, temperature / oracle behaviour), seed, round, objects, whether
the simulation went unstable. Frames are lossless PNG: at 64x64 video artefacts are as large as the objects.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from dataset_builders.base import Episode, Source, SourceError

GOAL_IMAGE_KEY = "observation.goal_image"


class ExplorationSource(Source):
    """The episodes of one exploration run folder (`RUN/episodes/episode_*.npz`)."""

    name = "exploration"
    license = "Apache-2.0"
    description = "exploration: affordhub exploration episodes (MuJoCo Panda, position-mode actions)"
    state_names = ("ee_x", "ee_y", "ee_z", "gripper_opening")
    action_names = ("target_x", "target_y", "target_z", "gripper")
    fps = 2  # one position-mode action per 0.5 s
    robot_type = "franka_panda_sim"
    extra_image_keys = (GOAL_IMAGE_KEY,)

    def read_folders(self) -> list[Path]:
        """Only the run's episodes are read, so the dataset may be written into the run folder (`RUN/dataset`)."""
        return [self.src / "episodes"]

    def list_items(self) -> list[str]:
        """The run's episode files, in episode order."""
        folder = self.src / "episodes"
        if not folder.is_dir():
            raise SourceError(folder, "no episodes folder: not an exploration run")
        return sorted(p.name for p in folder.glob("episode_*.npz"))

    def read_item(self, item: str) -> Iterator[Episode]:
        """One episode file -> one LeRobot episode."""
        from affordhub.exploration.buffer import EpisodeRecord

        try:
            record = EpisodeRecord.load(self.src / "episodes" / item)
        except ValueError as error:
            raise SourceError(self.src / "episodes" / item, str(error)) from error
        frames = record.frames
        actions = np.concatenate([record.actions, np.zeros((1, record.actions.shape[1]), np.float32)])
        sampler = record.metadata.get("goal_sampler", {})
        yield Episode(
            key=f"explore-{record.metadata.get('method')}-{record.metadata.get('seed')}-{record.index:06d}",
            frames=frames,
            fps=float(self.fps),
            task=f"explore ({sampler.get('type', record.metadata.get('method'))} goals)",
            state=record.states,
            action=actions,
            metadata={k: v for k, v in record.metadata.items() if k != "oracle_goal_positions"}
            | {"policy_steps": record.num_actions},
            images={GOAL_IMAGE_KEY: np.repeat(record.goal_image[None], len(frames), axis=0)},
        )


def export_dataset(
    run_dir: str | Path,
    out: str | Path | None = None,
    workers: int = 1,
    progress: bool = True,
    repo_id: str | None = None,
):
    """Write the run's episodes as a LeRobot dataset (default `RUN/dataset`); resumes an interrupted export."""
    from dataset_builders.writer import ConvertOptions, convert

    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / "dataset"
    source = ExplorationSource(run_dir)
    size = _image_size(run_dir)
    options = ConvertOptions(
        repo_id=repo_id, size=size, workers=workers, resume=out.exists(), progress=progress, image_format="png"
    )
    return convert(source, out, options)


def _image_size(run_dir: Path) -> int:
    """The image side of a run, from its run.json."""
    import json

    run_file = run_dir / "run.json"
    if not run_file.is_file():
        raise ValueError(f"{run_dir}: no run.json, not an exploration run folder")
    return int(json.loads(run_file.read_text())["image_size"])
