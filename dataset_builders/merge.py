"""Join converted datasets (e.g. the shards of one conversion) with lerobot's `aggregate_datasets`."""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Sequence
from pathlib import Path

from affordhub.utils.files import prepare_output_dir
from dataset_builders.assembly import finish_dataset, join_datasets, write_provenance
from dataset_builders.conversion import PROVENANCE_FILE, REPORT_FILE, ConversionError, ConversionReport


def merge_datasets(
    inputs: Sequence[Path], out: Path, *, repo_id: str | None = None, overwrite: bool = False
) -> ConversionReport:
    """Aggregate the datasets in `inputs` (in that order) into `out`, with joined provenance, report and card.

    Episodes keep the input order, so merging shards 0..K-1 of a conversion gives the episode order of the
    unsharded conversion, and its report is that conversion's (see `_shards_of_one_conversion`). When no
    input holds an episode (every item skipped), OUT gets only the report. Raises ConversionError for a
    missing input, a non-LeRobot folder or an existing OUT.
    """
    inputs = [Path(p) for p in inputs]
    out = Path(out)
    if not inputs:
        raise ConversionError("nothing to merge: give at least one dataset folder")
    for path in inputs:
        if not (path / "meta" / "info.json").is_file() and not (path / "meta" / REPORT_FILE).is_file():
            raise ConversionError(f"{path} is not a LeRobot dataset (no meta/info.json)")
    prepare_output_dir(
        out,
        inputs=inputs,
        overwrite=overwrite,
        can_resume=False,
        is_ours=lambda out: (out / "meta" / "info.json").is_file(),
        what="dataset",
        error=ConversionError,
    )
    started = time.time()
    reports = [_load_report(path) for path in inputs]
    # A shard whose items were all skipped has a report but no dataset: it adds only its skipped items.
    sharded = _shards_of_one_conversion(reports)
    shard_paths = inputs
    inputs = [path for path in inputs if (path / "meta" / "info.json").is_file()]
    repo_id = repo_id or f"local/{out.resolve().name}"
    staging = out.with_name(out.name + ".merging")
    shutil.rmtree(staging, ignore_errors=True)
    try:
        join_datasets(inputs, repo_id, staging)
    except (ValueError, KeyError) as error:
        shutil.rmtree(staging, ignore_errors=True)
        raise ConversionError(f"cannot merge: {error}") from error
    write_provenance(staging, _offset_provenance(inputs))
    names = list(dict.fromkeys(r.source for r in reports))
    fps = {r.fps for r in reports if r.episodes_written}
    if sharded:  # the report of the unsharded conversion, which these shards together are
        source, src, items_total = reports[0].source, reports[0].src, reports[0].items_total
        options = {**reports[0].options, "num_shards": 1, "shard_index": 0, "shards": len(reports)}
    else:
        source, src, items_total = (
            "+".join(names),
            ", ".join(str(p) for p in shard_paths),
            sum(r.items_total for r in reports),
        )
        options = {**reports[0].options, "merged_from": [str(p) for p in shard_paths]}
    report = ConversionReport(
        source=source,
        src=src,
        out=str(out),
        repo_id=repo_id,
        fps=fps.pop() if len(fps) == 1 else None,
        items_total=items_total,
        episodes_written=sum(r.episodes_written for r in reports),
        frames_written=sum(r.frames_written for r in reports),
        skipped=[entry for r in reports for entry in r.skipped],
        options=options,
        source_options=reports[0].source_options,
        parts=sum(r.parts for r in reports) if sharded else len(inputs),
        resumed=any(r.resumed for r in reports) if sharded else False,
    )
    finish_dataset(staging, report, started)
    if out.exists():
        out.rmdir()  # empty, as checked above
    staging.rename(out)
    return report


def _offset_provenance(inputs: Sequence[Path]):
    """The provenance rows of `inputs` in order, each `episode_index` shifted to its place in the merged dataset.

    A dataset without a provenance table (not written by affordhub) adds no rows but still shifts the indices.
    """
    episode_offset = 0
    for path in inputs:
        provenance = path / "meta" / PROVENANCE_FILE
        if provenance.is_file():
            for line in provenance.read_text().splitlines():
                record = json.loads(line)
                record["episode_index"] += episode_offset
                yield record
        episode_offset += json.loads((path / "meta" / "info.json").read_text())["total_episodes"]


def _shards_of_one_conversion(reports: Sequence[ConversionReport]) -> bool:
    """Whether `reports` are, in order, the shards 0..K-1 of one conversion (same source, SRC and options)."""

    def unsharded(report: ConversionReport) -> tuple:
        options = {k: v for k, v in report.options.items() if k not in ("shard_index", "workers")}
        return (
            report.source,
            report.src,
            json.dumps(report.source_options, sort_keys=True),
            json.dumps(options, sort_keys=True),
        )

    return all(
        r.options.get("num_shards") == len(reports)
        and r.options.get("shard_index") == index
        and unsharded(r) == unsharded(reports[0])
        for index, r in enumerate(reports)
    )


def _load_report(path: Path) -> ConversionReport:
    report_path = path / "meta" / REPORT_FILE
    if report_path.is_file():
        return ConversionReport.from_dict(json.loads(report_path.read_text()))
    info = json.loads((path / "meta" / "info.json").read_text())
    return ConversionReport(
        source="lerobot",
        src=str(path),
        out=str(path),
        repo_id="",
        fps=info["fps"],
        episodes_written=info["total_episodes"],
        frames_written=info["total_frames"],
    )
