"""What a conversion writes: the OUT policy, the resume fingerprint and the plan of its parts.

The work items of the source (after `--limit` and `--num-shards/--shard-index`) are cut into fixed
contiguous parts. The plan is saved in `OUT/.affordhub_work/state.json` on the first run and reused by
`--resume`, so part boundaries never depend on timing or on `--workers`; a resume with another source, other
options or changed source files is refused.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

from affordhub.utils.files import prepare_output_dir
from dataset_builders.base import Source, SourceError
from dataset_builders.conversion import (
    REPORT_FILE,
    WORK_DIR,
    ConversionError,
    ConversionReport,
    ConvertOptions,
    json_default,
    save_json,
    source_option_values,
)
from dataset_builders.parts import PartSpec

STATE_FILE = "state.json"


def contiguous_shard(items: list[str], num_shards: int, shard_index: int) -> list[str]:
    """Contiguous shard `shard_index` of `num_shards`: shards merged in order give the unsharded item order."""
    bounds = [round(i * len(items) / num_shards) for i in range(num_shards + 1)]
    return items[bounds[shard_index] : bounds[shard_index + 1]]


def listed_items(source: Source, options: ConvertOptions) -> list[str]:
    """The source's items in order, cut to `--limit` (before sharding); ConversionError if it cannot be listed."""
    try:
        items = list(source.list_items())
    except SourceError as error:
        raise ConversionError(f"cannot read the source: {error}") from error
    return items[: options.limit] if options.limit is not None else items


def _part_bounds(num_items: int, items_per_part: int, workers: int) -> list[tuple[int, int]]:
    # Small conversions are cut finer so every worker gets a part.
    per_part = max(1, min(items_per_part, math.ceil(num_items / workers))) if num_items else 1
    return [(start, min(start + per_part, num_items)) for start in range(0, num_items, per_part)]


def _probe_fps(source: Source, items: Sequence[str]) -> float:
    for item in items:
        try:
            for episode in source.read_item(item):
                return float(episode.fps)
        except SourceError:
            continue
    raise ConversionError("no readable episode to take the frame rate from; pass --fps")


def conversion_fingerprint(source: Source, options: ConvertOptions) -> dict:
    """What determines the content of the output (as saved in JSON); a resume must match it exactly."""
    fingerprint = {
        "source": type(source).name,
        "src": str(Path(source.src).resolve()),
        "source_options": source_option_values(source),
        "size": options.size,
        "fps": options.fps,
        "limit": options.limit,
        "image_format": options.image_format,
        "num_shards": options.num_shards,
        "shard_index": options.shard_index,
        "max_frame_pixels": options.max_frame_pixels,
        "max_episode_mb": options.max_episode_mb,
    }
    return json.loads(json.dumps(fingerprint, default=json_default))


def _is_dataset_folder(out: Path) -> bool:
    """Whether `out` holds a conversion (finished or not), so `--overwrite` may delete it."""
    return (out / WORK_DIR).exists() or (out / "meta" / "info.json").exists() or (out / "meta" / REPORT_FILE).exists()


def prepare_out(out: Path, options: ConvertOptions, inputs: list[Path]) -> ConversionReport | None:
    """Apply the OUT policy (OUT apart from the source's `inputs`); returns the saved report when a resumed conversion is complete."""
    work = out / WORK_DIR
    if (
        prepare_output_dir(
            out,
            inputs=inputs,
            resume=options.resume,
            overwrite=options.overwrite,
            is_ours=_is_dataset_folder,
            what="dataset",
            error=ConversionError,
        )
        != "resume"
    ):
        return None
    if work.exists():
        return None
    report_path = out / "meta" / REPORT_FILE
    if report_path.is_file() and (out / "meta" / "info.json").is_file():
        return ConversionReport.from_dict(json.loads(report_path.read_text()))
    raise ConversionError(f"{out} exists but holds no conversion to resume: pass --overwrite to replace it")


def check_finished_matches(report: ConversionReport, source: Source, options: ConvertOptions) -> None:
    """Refuse `--resume` into a finished OUT with another source or other options, as for an interrupted one."""
    wanted = conversion_fingerprint(source, options)
    saved = report.fingerprint or {  # reports written before the fingerprint was saved: what they recorded
        "source": report.source,
        "source_options": report.source_options,
        **{key: report.options[key] for key in wanted if key in report.options},
    }
    changed = sorted(key for key in wanted if key in saved and saved[key] != wanted[key])
    if changed:
        raise ConversionError(
            f"cannot resume: the finished conversion in {report.out} used different {', '.join(changed)}"
        )


def load_or_create_plan(source: Source, work: Path, options: ConvertOptions, items: list[str]) -> dict:
    """The plan in `work/state.json` (checked against this source and these options), or a new one saved there.

    `items` are the source's `listed_items`, listed (and so validated) before anything was written into OUT.
    The plan holds the fingerprint, the items of this shard, `items_total` (after `--limit`, before sharding),
    the part boundaries `parts` as (start, stop) item indices, and the integer `fps` of the output.
    """
    state_path = work / STATE_FILE
    fingerprint = conversion_fingerprint(source, options)
    items_total = len(items)
    items = contiguous_shard(items, options.num_shards, options.shard_index)
    if state_path.is_file():
        state = json.loads(state_path.read_text())
        if state["fingerprint"] != fingerprint:
            changed = sorted(k for k in fingerprint if state["fingerprint"].get(k) != fingerprint[k])
            raise ConversionError(f"cannot resume: the interrupted conversion used different {', '.join(changed)}")
        if state["items"] != items:
            raise ConversionError("cannot resume: the source's files changed since the interrupted conversion")
        return state
    nominal = type(source).fps
    if options.fps is not None and nominal and options.fps > nominal + 1e-6:
        raise ConversionError(
            f"--fps {options.fps:g} is above the source's {nominal:g} fps: frames are only subsampled"
        )
    fps = options.fps if options.fps is not None else (nominal or _probe_fps(source, items))
    if abs(fps - round(fps)) > 1e-6:
        raise ConversionError(f"the source runs at {fps:g} fps; LeRobot needs an integer rate: pass --fps")
    state = {
        "fingerprint": fingerprint,
        "items": items,
        "items_total": items_total,
        "parts": _part_bounds(len(items), options.items_per_part, options.workers),
        "fps": int(round(fps)),
    }
    save_json(state_path, state)
    return state


def part_specs(state: dict, work: Path, repo_id: str, options: ConvertOptions) -> list[PartSpec]:
    """The parts of a plan, each to be written into `work/parts/part-NNNNN/`."""
    return [
        PartSpec(
            i,
            state["items"][a:b],
            work / "parts" / f"part-{i:05d}",
            repo_id,
            state["fps"],
            options.size,
            options.image_format,
        )
        for i, (a, b) in enumerate(state["parts"])
    ]
