"""`affordhub study create`: build a pairwise study folder with every goal sampled once and stored as PNG.

Each question is one scene and two goals from two different models; the left/right order is random and
recorded (balanced: within every two questions of a pair, each model is on the left once). Pairs of models take
turns, each pair's questions go through the scenes in a shuffled order, and a model samples all the goals it
needs for a scene in one seeded call, so the same command makes the same study.
Attention checks show one model goal against pure noise; the expected answer is the model goal.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import random
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from affordhub.study.manifest import (
    ANSWERS_NAME,
    DEFAULT_INSTRUCTIONS,
    FORMAT,
    FORMAT_VERSION,
    MANIFEST_NAME,
    NOISE_MODEL,
    Question,
    StudyError,
)
from affordhub.study.models import MAX_TEMPERATURE, MIN_TEMPERATURE, ModelSpec, load_goal_model
from affordhub.study.store import AnswerStore
from affordhub.utils.files import prepare_output_dir
from affordhub.utils.images import center_crop_resize, to_float, to_uint8


@dataclass
class StudyPlan:
    """What `create_study` builds: the models, the scenes, how many questions, timing and seeds."""

    models: list[ModelSpec]
    scenes: list[tuple[str, np.ndarray]]  # (origin, (S, S, 3) uint8), S = image_size
    questions: int
    image_size: int
    attention_checks: int = 0
    seed: int = 0
    temperature: float = 1.0
    initial_seconds: float = 1.0
    display_seconds: float = 3.0
    instructions: str = DEFAULT_INSTRUCTIONS
    command: list[str] = field(default_factory=list)

    def check(self) -> None:
        """Raise ValueError for a plan that cannot make a study."""
        if len(self.models) < 2:
            raise ValueError(f"a pairwise study needs at least 2 models, got {len(self.models)}")
        if NOISE_MODEL in {m.name for m in self.models}:
            raise ValueError(f"model name {NOISE_MODEL!r} is reserved for the attention checks")
        if self.questions < 1:
            raise ValueError(f"--questions must be >= 1, got {self.questions}")
        if self.attention_checks < 0:
            raise ValueError(f"--attention-checks must be >= 0, got {self.attention_checks}")
        if not self.scenes:
            raise ValueError("no scenes")
        if not (0 < self.display_seconds < math.inf and 0 <= self.initial_seconds < math.inf):
            raise ValueError("--display-seconds must be > 0 and --initial-seconds >= 0, both finite")
        if not MIN_TEMPERATURE <= self.temperature <= MAX_TEMPERATURE:
            raise ValueError(f"--temperature must be in [{MIN_TEMPERATURE}, {MAX_TEMPERATURE}], got {self.temperature}")


def plan_questions(plan: StudyPlan) -> list[dict]:
    """The questions as (id, kind, scene index, left model, right model, expected) dicts, before sampling."""
    rng = random.Random(plan.seed)
    names = [m.name for m in plan.models]
    pairs = list(itertools.combinations(names, 2))
    scene_cycles = {pair: _shuffled_cycle(len(plan.scenes), rng) for pair in pairs}
    swap_cycles = {pair: _shuffled_cycle(2, rng) for pair in pairs}  # each model left half the time, random order
    planned = []
    for i in range(plan.questions):
        pair = pairs[i % len(pairs)]
        left, right = pair[::-1] if next(swap_cycles[pair]) else pair
        planned.append(dict(id=f"q{i:04d}", kind="pair", scene=next(scene_cycles[pair]), left=left, right=right))
    attention_scenes = _shuffled_cycle(len(plan.scenes), rng)
    noise_sides = _shuffled_cycle(2, rng)
    for i in range(plan.attention_checks):
        model = names[i % len(names)]
        noise_side = ("left", "right")[next(noise_sides)]
        left, right = (NOISE_MODEL, model) if noise_side == "left" else (model, NOISE_MODEL)
        planned.append(
            dict(
                id=f"a{i:04d}",
                kind="attention",
                scene=next(attention_scenes),
                left=left,
                right=right,
                expected="right" if noise_side == "left" else "left",
            )
        )
    return planned


def _absolute_if_local(source: str) -> str:
    """A local model folder as an absolute path (the server may run elsewhere); Hub ids and `copy` as given."""
    return str(Path(source).resolve()) if Path(source).is_dir() else source


def _shuffled_cycle(n: int, rng: random.Random):
    """0..n-1 in a fresh shuffled order each round, forever."""
    while True:
        order = list(range(n))
        rng.shuffle(order)
        yield from order


def load_models(specs: list[ModelSpec]) -> dict:
    """name -> loaded goal model, in the given order; raises ValueError naming the model that fails."""
    models = {}
    for spec in specs:
        try:
            models[spec.name] = load_goal_model(spec.source)
        except ValueError as error:
            raise ValueError(f"model {spec.name}: {error}") from None
    return models


def default_image_size(models: dict) -> int:
    """The largest input size among the models (64 when none declares one, e.g. only `copy`)."""
    return max([m.image_size for m in models.values() if m.image_size] or [64])


def create_study(plan: StudyPlan, out: str | Path, models: dict | None = None, progress=None) -> Path:
    """Sample every goal, write the study folder `out` (which must not exist or be empty), return its path.

    `models`: the plan's models already loaded (`load_models`), loaded here when None; `progress`: a tqdm-like
    class for a progress bar. Written into a sibling temporary folder and renamed at the end: a failed or
    killed run leaves no study.
    """
    import torch
    from PIL import Image

    plan.check()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise StudyError(f"{out}: exists and is not a folder")
    prepare_output_dir(  # a study's answers are precious: never resumed into, never overwritten
        out,
        error=StudyError,
        inputs=[m.source for m in plan.models if m.source != "copy"],
        can_resume=False,
        can_overwrite=False,
    )
    planned = plan_questions(plan)
    if models is None:
        models = load_models(plan.models)

    partial = out.with_name(f".{out.name}.partial-{os.getpid()}")
    shutil.rmtree(partial, ignore_errors=True)
    (partial / "scenes").mkdir(parents=True)
    (partial / "goals").mkdir()
    try:
        scene_ids = [f"s{i:03d}" for i in range(len(plan.scenes))]
        for scene_id, (_, pixels) in zip(scene_ids, plan.scenes):
            Image.fromarray(pixels).save(partial / "scenes" / f"{scene_id}.png")

        # goals[(question id, side)] = uint8 image; each model samples per scene in one seeded call
        goals: dict[tuple[str, str], np.ndarray] = {}
        model_sizes = {}
        tasks = [(m, s) for m in models for s in range(len(plan.scenes))]
        bar = progress(total=len(tasks), desc="sampling goals", unit="scene") if progress else None
        for model_index, name in enumerate(models):
            model = models[name]
            size = model.image_size or plan.image_size
            model_sizes[name] = size
            device = getattr(model, "device", torch.device("cpu"))
            for scene_index, (_, pixels) in enumerate(plan.scenes):
                slots = [
                    (q["id"], side)
                    for q in planned
                    if q["scene"] == scene_index
                    for side in ("left", "right")
                    if q[side] == name
                ]
                if bar:
                    bar.update(1)
                if not slots:
                    continue
                scene = to_float(center_crop_resize(pixels, size))[None]
                generator = torch.Generator(device).manual_seed(
                    plan.seed * 1_000_003 + model_index * 10_007 + scene_index
                )
                with torch.no_grad():
                    sampled = model.sample_goals(
                        scene.to(device), num_samples=len(slots), temperature=plan.temperature, generator=generator
                    )
                for slot, goal in zip(slots, sampled[0]):
                    goals[slot] = to_uint8(goal)
        if bar:
            bar.close()
        noise = np.random.default_rng(plan.seed)
        for q in planned:
            for side in ("left", "right"):
                if q[side] == NOISE_MODEL:
                    goals[(q["id"], side)] = noise.integers(
                        0, 256, (plan.image_size, plan.image_size, 3), dtype=np.uint8
                    )

        questions = []
        for q in planned:
            images = {}
            for side in ("left", "right"):
                images[side] = f"goals/{q['id']}_{side}.png"
                Image.fromarray(goals[(q["id"], side)]).save(partial / images[side])
            questions.append(
                Question(
                    q["id"],
                    q["kind"],
                    scene_ids[q["scene"]],
                    q["left"],
                    images["left"],
                    q["right"],
                    images["right"],
                    q.get("expected"),
                ).to_dict()
            )
        manifest = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "created_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "command": plan.command,
            "seed": plan.seed,
            "temperature": plan.temperature,
            "image_size": plan.image_size,
            "initial_seconds": plan.initial_seconds,
            "display_seconds": plan.display_seconds,
            "instructions": plan.instructions,
            "models": [
                {"name": s.name, "source": _absolute_if_local(s.source), "image_size": model_sizes[s.name]}
                for s in plan.models
            ],
            "scenes": [
                {"id": i, "image": f"scenes/{i}.png", "origin": origin}
                for i, (origin, _) in zip(scene_ids, plan.scenes)
            ],
            "questions": questions,
        }
        (partial / MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + "\n")
        AnswerStore(partial / ANSWERS_NAME).initialize()
        if out.is_dir():
            out.rmdir()
        os.replace(partial, out)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return out
