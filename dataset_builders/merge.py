"""Join converted datasets (e.g. the shards of one conversion) with lerobot's `aggregate_datasets`."""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Sequence
from pathlib import Path

from affordhub.utils.files import prepare_output_dir
from dataset_builders.writer import PROVENANCE_FILE, REPORT_FILE, ConversionError, ConversionReport


def merge_datasets(inputs: Sequence[Path], out: Path, *, repo_id: str | None = None, overwrite: bool = False) -> ConversionReport:
    """Aggregate the datasets in `inputs` (in that order) into `out`, with joined provenance, report and card.

    Episodes keep the input order, so merging shards 0..K-1 of a conversion gives the episode order of the
    unsharded conversion. Raises ConversionError for a missing input, a non-LeRobot folder or an existing OUT.
    """
    from lerobot.datasets.aggregate import aggregate_datasets

    from dataset_builders.card import write_dataset_card

    inputs = [Path(p) for p in inputs]
    out = Path(out)
    if not inputs:
        raise ConversionError("nothing to merge: give at least one dataset folder")
    for path in inputs:
        if not (path / "meta" / "info.json").is_file() and not (path / "meta" / REPORT_FILE).is_file():
            raise ConversionError(f"{path} is not a LeRobot dataset (no meta/info.json)")
    prepare_output_dir(out, overwrite=overwrite, can_resume=False, is_ours=lambda out: (out / "meta" / "info.json").is_file(),
                       what="dataset", error=ConversionError)
    started = time.time()
    reports = [_load_report(path) for path in inputs]
    # A shard whose items were all skipped has a report but no dataset: it adds only its skipped items.
    inputs = [path for path in inputs if (path / "meta" / "info.json").is_file()]
    if not inputs:
        raise ConversionError("none of the inputs holds any episode")
    repo_id = repo_id or f"local/{out.resolve().name}"
    staging = out.with_name(out.name + ".merging")
    shutil.rmtree(staging, ignore_errors=True)
    try:
        aggregate_datasets([repo_id] * len(inputs), repo_id, roots=inputs, aggr_root=staging)
    except (ValueError, KeyError) as error:
        shutil.rmtree(staging, ignore_errors=True)
        raise ConversionError(f"cannot merge: {error}") from error
    episode_offset = 0
    with (staging / "meta" / PROVENANCE_FILE).open("w") as handle:
        for path in inputs:
            provenance = path / "meta" / PROVENANCE_FILE
            count = json.loads((path / "meta" / "info.json").read_text())["total_episodes"]
            if provenance.is_file():
                for line in provenance.read_text().splitlines():
                    record = json.loads(line)
                    record["episode_index"] += episode_offset
                    handle.write(json.dumps(record) + "\n")
            episode_offset += count
    names = list(dict.fromkeys(r.source for r in reports))
    fps = {r.fps for r in reports if r.episodes_written}
    report = ConversionReport(
        source="+".join(names),
        src=", ".join(str(p) for p in inputs),
        out=str(out),
        repo_id=repo_id,
        fps=fps.pop() if len(fps) == 1 else None,
        items_total=sum(r.items_total for r in reports),
        episodes_written=sum(r.episodes_written for r in reports),
        frames_written=sum(r.frames_written for r in reports),
        skipped=[entry for r in reports for entry in r.skipped],
        options={**reports[0].options, "merged_from": [str(p) for p in inputs]},
        source_options=reports[0].source_options,
        parts=len(inputs),
        elapsed_s=round(time.time() - started, 3),
        finished_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    )
    report.save(staging / "meta" / REPORT_FILE)
    write_dataset_card(staging, report)
    if out.exists():
        out.rmdir()  # empty, as checked above
    staging.rename(out)
    return report


def _load_report(path: Path) -> ConversionReport:
    report_path = path / "meta" / REPORT_FILE
    if report_path.is_file():
        return ConversionReport.from_dict(json.loads(report_path.read_text()))
    info = json.loads((path / "meta" / "info.json").read_text())
    return ConversionReport(
        source="lerobot", src=str(path), out=str(path), repo_id="", fps=info["fps"],
        episodes_written=info["total_episodes"], frames_written=info["total_frames"],
    )
