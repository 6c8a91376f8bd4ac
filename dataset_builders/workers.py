"""Run the parts of a conversion: in this process with `--workers 1`, else in a pool of `spawn` workers.

Parts already complete (their `part.json` exists, from an earlier run) are read back, not written again; the
progress bar counts work items, the workers report each finished item through a queue.
"""

from __future__ import annotations

import json

from affordhub.utils.pool import spawn_context, spawn_pool
from dataset_builders.base import Source
from dataset_builders.conversion import ConversionError
from dataset_builders.parts import PartSpec, write_part


def run_parts(source: Source, specs: list[PartSpec], workers: int, progress: bool = True) -> list[dict]:
    """Write every part of `specs` that is not complete yet; returns all part summaries in part order."""
    from tqdm import tqdm

    summaries: dict[int, dict] = {}
    todo = []
    for spec in specs:
        if spec.summary_file.is_file():
            summaries[spec.index] = json.loads(spec.summary_file.read_text())
        else:
            todo.append(spec)
    total = sum(len(s.items) for s in specs)
    bar = tqdm(
        total=total,
        initial=total - sum(len(s.items) for s in todo),
        unit="item",
        desc=f"convert {type(source).name}",
        disable=not progress,
    )
    if workers == 1 or len(todo) <= 1:
        for spec in todo:
            summaries[spec.index] = write_part(source, spec, on_item=lambda: bar.update(1))
    else:
        summaries.update(_run_parts_in_workers(source, todo, workers, bar))
    bar.close()
    return [summaries[spec.index] for spec in specs]


# The source and the progress queue of a worker process, set once when the pool starts it.
_worker_source: Source | None = None
_worker_progress = None


def _init_worker(source: Source, progress_queue) -> None:
    global _worker_source, _worker_progress
    _worker_source, _worker_progress = source, progress_queue


def _write_part_in_worker(spec: PartSpec) -> dict:
    return write_part(_worker_source, spec, on_item=lambda: _worker_progress.put(1), in_worker=True)


def _run_parts_in_workers(source: Source, todo: list[PartSpec], workers: int, bar) -> dict[int, dict]:
    import queue
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    progress = spawn_context().Queue()  # handed to the workers at start-up (no manager process to outlive us)
    with spawn_pool(min(workers, len(todo)), _init_worker, (source, progress)) as pool:
        pending = {pool.submit(_write_part_in_worker, spec) for spec in todo}
        results = {}
        while pending:
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            for future in done:
                try:
                    summary = future.result()
                except BrokenProcessPool:  # a worker died (killed, out of memory, or a crash in a decoder)
                    raise ConversionError(
                        "a worker process died while converting; the finished parts are kept: rerun with --resume "
                        "(an item it died reading is then skipped by name)"
                    ) from None
                results[summary["index"]] = summary
            try:
                while True:
                    bar.update(progress.get_nowait())
            except queue.Empty:
                pass
    return results
