"""Run goal samplers on the held-out scenes and write the goal-quality table (`affordhub metrics`).

Models are loaded with `affordhub.goals.load_goal_sampler` (the affordance policy and the baselines); any
`affordhub.goals.GoalSampler` (`sample_goals(images, num_samples, temperature, generator)`) can be scored.
Two reference rows come with every table:

- `copy the input`: every goal is the input itself (plausible by construction, and useless: it changes nothing);
- `held-out pairs`: the real last frame of each scene's scripted interaction, i.e. what the passive data's
  (current, goal) pairs show; the change figures a sampler should approach.

Models that can reconstruct (`encode` / `decode`) also get a `reconstruction` row: the VQ-VAE's round trip of the
input, which separates what the autoencoder loses (colours, sizes) from what the prior imagines.

Every row is also compared with the held-out pairs on where objects go (`affordhub.metrics.distribution`): the
energy distance of its move features to the pairs', its per-object rates and, for a move prior, its bits per
move on the pairs. A written control is a `--model` too: `written:random-translation` moves one object uniformly.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affordhub.metrics.distribution import distribution_row, held_out_move_bits
from affordhub.metrics.goal_quality import GoalReadback, readback_dict, score_scene, summarize
from affordhub.metrics.scenes import Scene
from affordhub.metrics.segmentation import rendered_palette
from affordhub.utils.files import write_json_atomic, write_text_atomic

COPY_ROW = "copy the input"
PAIRS_ROW = "held-out pairs"


@dataclass(frozen=True)
class SamplingOptions:
    """How goals are drawn: per scene `num_samples` goals, seeded, with temperature / top-k / top-p."""

    num_samples: int = 8
    seed: int = 0
    temperature: float = 1.0
    top_k: int | None = None
    top_p: float | None = None
    copy_bias: float = 0.0  # shift of the copy gate's logit (affordance priors with the copy path)


def _model_size(model, default: int) -> int:
    """The side of the images a goal sampler takes (`GoalSampler.image_size`, else its config's)."""
    size = getattr(model, "image_size", None) or getattr(getattr(model, "config", None), "image_size", None)
    return int(size or default)


def _to_model_input(images: np.ndarray, size: int):
    """uint8 (B, H, W, 3) scene images -> float (B, 3, size, size) in [0, 1] (area-resized when needed)."""
    import torch

    from affordhub.utils.images import to_float

    tensor = to_float(images)
    if tensor.shape[-1] != size:
        tensor = torch.nn.functional.interpolate(tensor, size=(size, size), mode="area")
    return tensor


def _to_scene_images(images, size: int) -> np.ndarray:
    """float (B, 3, h, w) model outputs -> uint8 (B, size, size, 3) at the scenes' size."""
    import torch

    from affordhub.utils.images import to_uint8

    if images.shape[-1] != size:
        images = torch.nn.functional.interpolate(images.float(), size=(size, size), mode="area")
    return to_uint8(images)


SCENES_PER_BATCH = 16  # scenes whose goals one sampler call draws (num_samples each)


def sample_scene_goals(sampler, scenes: list[Scene], options: SamplingOptions) -> np.ndarray:
    """Goals (S, N, H, W, 3) uint8 for every scene, each scene from its own seeded stream.

    Scenes are sampled `SCENES_PER_BATCH` at a time with one generator per scene (`affordhub.utils.generators`),
    so a scene's goals do not depend on the scene count or on the other scenes of its batch (up to the float
    rounding of the batched network).
    """
    import torch

    scene_size = scenes[0].image.shape[0]
    size = _model_size(sampler, scene_size)
    device = getattr(sampler, "device", "cpu")
    filtering = {
        k: v
        for k, v in (("top_k", options.top_k), ("top_p", options.top_p), ("copy_bias", options.copy_bias or None))
        if v is not None
    }
    goals = []
    for first in range(0, len(scenes), SCENES_PER_BATCH):
        batch = scenes[first : first + SCENES_PER_BATCH]
        generators = [torch.Generator(device).manual_seed(options.seed * 100003 + scene.index) for scene in batch]
        with torch.no_grad():
            sampled = sampler.sample_goals(
                _to_model_input(np.stack([scene.image for scene in batch]), size),
                num_samples=options.num_samples,
                temperature=options.temperature,
                generator=generators,
                **filtering,
            )
        goals.extend(_to_scene_images(scene_goals, scene_size) for scene_goals in sampled)
    return np.stack(goals)


def reconstruct_scenes(model, scenes: list[Scene]) -> np.ndarray:
    """The model's VQ-VAE round trip of each scene's input: (S, 1, H, W, 3) uint8."""
    import torch

    scene_size = scenes[0].image.shape[0]
    images = _to_model_input(np.stack([s.image for s in scenes]), _model_size(model, scene_size))
    with torch.no_grad():
        decoded = model.decode(model.encode(images))
    return _to_scene_images(decoded, scene_size)[:, None]


def evaluate_goals(
    scenes: list[Scene], goals: np.ndarray, pairs: list[GoalReadback] | None = None
) -> tuple[dict, list[dict]]:
    """The summary row and per-goal readbacks of goals (S, N, H, W, 3) uint8 for `scenes`; with the held-out
    pairs' readbacks `pairs` (`pair_readbacks`), the row also has the where-objects-go figures against them."""
    palette = rendered_palette(scenes[0].image.shape[0])
    scores = [score_scene(scene, scene_goals, palette) for scene, scene_goals in zip(scenes, goals)]
    details = [
        {"scene": scene.index, "goal": g, **readback_dict(r)}
        for scene, s in zip(scenes, scores)
        for g, r in enumerate(s.readbacks)
    ]
    row = summarize(scores)
    if pairs is not None:
        row.update(distribution_row([r for s in scores for r in s.readbacks], pairs))
    return row, details


def pair_readbacks(scenes: list[Scene]) -> list[GoalReadback]:
    """The readback of each scene's real goal (the held-out pair), one per scene."""
    palette = rendered_palette(scenes[0].image.shape[0])
    return [score_scene(scene, scene.real_goal[None], palette).readbacks[0] for scene in scenes]


def reference_rows(scenes: list[Scene], num_samples: int) -> dict[str, dict]:
    """The `copy the input` and `held-out pairs` rows; the latter also carries `true_state`, the same pairs'
    interaction statistics from the simulator's true object poses (`affordhub.sim.interaction`)."""
    from affordhub.sim.interaction import interaction_stats, summarize_interactions

    copies = np.stack([np.repeat(s.image[None], num_samples, 0) for s in scenes])
    real = np.stack([s.real_goal[None] for s in scenes])
    reference = pair_readbacks(scenes)
    pairs = evaluate_goals(scenes, real, reference)[0]
    pairs["true_state"] = summarize_interactions(
        interaction_stats(np.stack([s.start_poses[:, :3], s.end_poses[:, :3]]), [o["half_size"] for o in s.objects])
        for s in scenes
    )
    return {COPY_ROW: evaluate_goals(scenes, copies, reference)[0], PAIRS_ROW: pairs}


def scene_move_bits(model, scenes: list[Scene]) -> dict:
    """`held_out_move_bits` of `model` on the scenes' held-out pairs (at the model's image size)."""
    size = _model_size(model, scenes[0].image.shape[0])
    current = _to_model_input(np.stack([s.image for s in scenes]), size)
    return held_out_move_bits(model, current, _to_model_input(np.stack([s.real_goal for s in scenes]), size))


COLUMNS = (
    ("objects_present", "objects present in colour", "pct"),
    ("goals_inventing", "goals inventing an object", "pct"),
    ("change_rate", "change rate", "pct"),
    ("valid_change_rate", "valid change (changed, all kept, none invented)", "pct"),
    ("stack_rate", "goals stacking an object", "pct"),
    ("push_rate", "goals moving one on the table", "pct"),
    ("move_energy_cm", "where objects go: energy distance to the pairs (cm)", "bits"),
    ("move_bits", "held-out bits per move", "bits"),
    ("mean_move_cm", "mean move (cm)", "num"),
    ("diversity_rmse", "diversity (pairwise RMSE)", "num"),
    ("goal_to_reachable_rmse", "to nearest reachable (RMSE)", "num"),
    ("plausibility_ratio", "vs input's own", "ratio"),
)


def _cell(value, kind: str) -> str:
    if value is None:
        return "–"
    if kind == "pct":
        return f"{100 * value:.0f} %"
    if kind == "ratio":
        return f"{value:.2f}×"
    if kind == "bits":
        return f"{value:.2f}"
    return f"{value:.3f}" if abs(value) < 1 else f"{value:.1f}"


def table_cells(row: dict) -> list[str]:
    """One row's figures formatted as in the markdown table (column order of `COLUMNS`)."""
    return [_cell(row.get(key), kind) for key, _, kind in COLUMNS]


def markdown_table(rows: dict[str, dict]) -> str:
    """The rows as a markdown table, one row per model or reference."""
    header = "| model | " + " | ".join(title for _, title, _ in COLUMNS) + " |"
    rule = "|---|" + "---|" * len(COLUMNS)
    lines = [header, rule]
    for name, row in rows.items():
        lines.append(f"| {name} | " + " | ".join(table_cells(row)) + " |")
    return "\n".join(lines)


def per_object_table(rows: dict[str, dict]) -> str:
    """Per object colour, the share of goals keeping it / moving it, one row per model or reference."""
    colors = sorted({c for row in rows.values() for c in row.get("per_object", {})})
    lines = ["| model | " + " | ".join(f"{c}: kept / moved" for c in colors) + " |", "|---|" + "---|" * len(colors)]
    for name, row in rows.items():
        rates = row.get("per_object", {})
        cells = [
            f"{100 * rates[c]['kept']:.0f} / {100 * rates[c]['moved']:.0f} %" if c in rates else "–" for c in colors
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_report(out: Path, rows: dict[str, dict], details: dict[str, list[dict]], meta: dict) -> tuple[Path, Path]:
    """Write OUT/metrics.json (rows, per-goal readbacks, settings) and OUT/metrics.md; returns both paths."""
    out.mkdir(parents=True, exist_ok=True)
    json_path, md_path = out / "metrics.json", out / "metrics.md"
    payload = {"meta": meta, "rows": rows, "goals": details}
    write_json_atomic(json_path, payload, indent=1)
    text = (
        f"# Goal quality on {meta['scenes']} simulator scenes with {meta['scene_objects']} objects\n\n"
        f"Command: `{meta['command']}`\n\n{markdown_table(rows)}\n\n"
        f"Per object (share of the goals of scenes holding it):\n\n{per_object_table(rows)}\n\n"
        "Rates are shares of goals (objects present: share of input objects). Diversity and distances are RMSE "
        "on images in [0, 1]; *to nearest reachable* is the distance to the closest of the scene's reachable "
        "configurations, *vs input's own* divides it by the input's distance to the same bank. "
        "*Where objects go* is the energy distance between the goals' move features (the displacement of the object "
        "moved most and how far from the other objects it ends, cm) and the held-out pairs' (0: the same "
        "distribution); *bits per move* is a move prior's NLL of the pairs' own offsets "
        f"(a uniform draw: {_uniform_bits(rows)}). "
        f"From the simulator's true poses, the held-out pairs moved an object in "
        f"{100 * rows[PAIRS_ROW]['true_state']['moved']:.0f} % and stacked one in "
        f"{100 * rows[PAIRS_ROW]['true_state']['stacked']:.0f} % of the scenes. "
        f"Sampling: {meta['sampling']}. Wall time {meta['seconds']:.0f} s.\n"
    )
    write_text_atomic(md_path, text)
    return json_path, md_path


def _uniform_bits(rows: dict[str, dict]) -> str:
    uniform = sorted({row["uniform_move_bits"] for row in rows.values() if row.get("uniform_move_bits")})
    return " / ".join(f"{bits:.2f} bits" for bits in uniform) or "no move prior here"


def save_goal_grid(path: Path, scenes: list[Scene], goals: np.ndarray, scale: int = 3) -> Path:
    """A PNG grid: one row per scene, the input first, then its goals; cells `scale`× nearest-neighbour."""
    import torch

    from affordhub.utils.images import save_image_grid, to_float

    rows = np.stack([np.concatenate([s.image[None], g]) for s, g in zip(scenes, goals)])  # (S, 1 + N, H, W, 3)
    cells = to_float(rows)
    enlarged = torch.nn.functional.interpolate(cells.flatten(0, 1), scale_factor=scale, mode="nearest")
    return save_image_grid(enlarged.unflatten(0, cells.shape[:2]), path)


def run_metrics(
    models: dict[str, str],
    scenes: list[Scene],
    options: SamplingOptions,
    out: Path | None = None,
    command: str = "",
    grids: bool = True,
    progress: bool = False,
) -> dict[str, dict]:
    """Score every model of `models` (name -> path) and the references on `scenes`; write OUT if given."""
    from tqdm import tqdm

    from affordhub.goals import load_goal_sampler

    started = time.perf_counter()
    rows: dict[str, dict] = {}
    details: dict[str, list[dict]] = {}
    pairs = pair_readbacks(scenes)
    for name, path in tqdm(models.items(), desc="models", unit="model", disable=not progress):
        model = load_goal_sampler(path)
        goals = sample_scene_goals(model, scenes, options)
        rows[name], details[name] = evaluate_goals(scenes, goals, pairs)
        rows[name].update(scene_move_bits(model, scenes))
        if hasattr(model, "encode") and hasattr(model, "decode"):
            rows[f"{name} (reconstruction)"] = evaluate_goals(scenes, reconstruct_scenes(model, scenes))[0]
        if out is not None and grids:
            save_goal_grid(out / f"goals_{file_slug(name)}.png", scenes[:6], goals[:6])
    rows.update(reference_rows(scenes, options.num_samples))
    if out is not None:
        meta = {
            "command": command,
            "scenes": len(scenes),
            "scene_objects": scenes[0].object_set,
            "models": models,
            "seconds": time.perf_counter() - started,
            "sampling": (
                f"{options.num_samples} goals per scene, seed {options.seed}, temperature "
                f"{options.temperature}, top-k {options.top_k}, top-p {options.top_p}, copy bias {options.copy_bias}"
            ),
            "scene_behaviours": [s.behaviour for s in scenes],
        }
        write_report(out, rows, details, meta)
    return rows


def file_slug(name: str) -> str:
    """`name` with every character but letters, digits and -_. replaced by _, for file names."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def record_goal_quality(policy, policy_dir: str | Path, rows: dict[str, dict], command: str, samples: int) -> None:
    """Store the table in the `policy` folder's `training_metadata.json` and re-render its model card (README.md).

    `rows` are `run_metrics` rows (the model's own, its reconstruction and the references).
    """
    from affordhub.policies.affordance.checkpoint import METADATA_NAME
    from affordhub.policies.affordance.model_card import render_model_card

    folder = Path(policy_dir)
    metadata_path = folder / METADATA_NAME
    metadata = json.loads(metadata_path.read_text()) if metadata_path.exists() else {}
    scenes = next(iter(rows.values()))["scenes"]
    metadata["goal_quality"] = {
        "command": command,
        "scenes": scenes,
        "samples": samples,
        "columns": [title for _, title, _ in COLUMNS],
        "rows": {name: table_cells(row) for name, row in rows.items()},
        "figures": rows,
    }
    tmp = metadata_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(metadata, indent=2))
    tmp.replace(metadata_path)
    policy.training_metadata = metadata
    render_model_card(policy.config, metadata).save(str(folder / "README.md"))
