"""The one shared writer: any registered `Source` -> a LeRobot v3 dataset written by lerobot itself.

`convert` runs a conversion in four steps, each in its own module, and survives SIGKILL between any two:
1. planning (`dataset_builders.planning`): the OUT policy, then the work items cut into fixed contiguous
   parts, saved in `OUT/.affordhub_work/state.json` on the first run and reused by `--resume`.
2. parts (`dataset_builders.parts`): each part is written as a complete LeRobot dataset in
   `parts/part-NNNNN.tmp/` and atomically renamed to `parts/part-NNNNN/` when done. A killed run loses at
   most the parts in flight; `--resume` writes them again from scratch, so no episode is lost or written twice.
3. the worker pool (`dataset_builders.workers`): with `--workers N`, N parts are decoded, resized and written
   at the same time in worker processes.
4. assembly (`dataset_builders.assembly`): the finished parts are joined in part order, with the provenance
   table, the conversion report and the dataset card, and published into OUT.

The options, the report and the error (`dataset_builders.conversion`) are importable from here too, as the
types of `convert`'s signature.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path

from dataset_builders.assembly import assemble_parts, publish
from dataset_builders.base import Source
from dataset_builders.conversion import (
    REPORT_FILE,
    WORK_DIR,
    ConversionError,
    ConversionReport,
    ConvertOptions,
    source_option_values,
)
from dataset_builders.parts import exclusive_lock
from dataset_builders.planning import (
    check_finished_matches,
    listed_items,
    load_or_create_plan,
    part_specs,
    prepare_out,
)
from dataset_builders.workers import run_parts

__all__ = ["ConversionError", "ConversionReport", "ConvertOptions", "convert"]


def convert(source: Source, out: Path, options: ConvertOptions) -> ConversionReport:
    """Convert every work item of `source` into a LeRobot v3 dataset at `out`.

    Bad items are skipped and listed in the report; the report is saved in `out/meta/`.
    Raises ConversionError when the conversion cannot start (bad options, unusable SRC, OUT exists).
    """
    options.validate()
    source.limits = options.decode_limits
    out = Path(out)
    started = time.time()
    finished = prepare_out(out, options, source.read_folders())
    if finished is not None:
        check_finished_matches(finished, source, options)
        return finished
    work = out / WORK_DIR
    resumed = work.exists()
    repo_id = options.repo_id or f"local/{out.resolve().name}"
    report = ConversionReport(
        source=type(source).name,
        src=str(source.src),
        out=str(out),
        repo_id=repo_id,
        options={k: v for k, v in dataclasses.asdict(options).items() if k not in ("resume", "overwrite", "progress")},
        source_options=source_option_values(source),
        resumed=resumed,
    )
    # Listing reads and checks the whole index of the source (annotations, split lists): bad input stops here,
    # before OUT holds a work folder.
    items = listed_items(source, options)
    out_existed = out.exists()
    try:
        work.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ConversionError(f"{out} cannot be written: {error.strerror or error}") from None
    with exclusive_lock(work / "conversion.lock", wait=False):
        if not (work / "assembled").is_dir():
            try:
                state = load_or_create_plan(source, work, options, items)
            except ConversionError:
                if not resumed:  # a conversion that could not start leaves OUT as it found it
                    shutil.rmtree(work)
                    if not out_existed:
                        out.rmdir()
                raise
            report.fps, report.items_total, report.parts = state["fps"], state["items_total"], len(state["parts"])
            report.fingerprint = state["fingerprint"]
            specs = part_specs(state, work, repo_id, options)
            summaries, worker_plan = run_parts(source, specs, options.workers, options.progress)
            report.workers_used, report.workers_note = worker_plan.workers, worker_plan.note or ""
            assemble_parts(work, summaries, report, started, options.progress)
        publish(work, out)
    report = ConversionReport.from_dict(json.loads((out / "meta" / REPORT_FILE).read_text()))
    if options.push_to_hub and report.episodes_written:
        from dataset_builders.hub import push_dataset

        push_dataset(out, report.repo_id, private=options.private)
    return report
