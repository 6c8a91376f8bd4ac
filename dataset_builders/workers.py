"""Run the parts of a conversion: in this process with `--workers 1`, else in a pool of `spawn` workers.

Parts already complete (their `part.json` exists, from an earlier run) are read back, not written again; the
progress bar counts work items, the workers report each finished item through a queue.

The pool is sized from the cores that are free (`affordhub.utils.threads.free_cores`): more worker processes than
free cores only take turns on them, and each one's video encoder then competes with the others, so a second worker
on a busy machine makes the conversion slower, not faster. Each worker's encoder gets the free cores divided among
the workers.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass

from affordhub.utils.pool import spawn_context, spawn_pool
from affordhub.utils.threads import free_cores
from dataset_builders.base import Source
from dataset_builders.conversion import ConversionError
from dataset_builders.parts import PartSpec, write_part


@dataclass(frozen=True)
class WorkerPlan:
    """How many processes write parts at once, and the video-encoder threads each one's codec gets."""

    requested: int
    workers: int
    encoder_threads: int | None  # None: the codec's own default (one process, nothing to share the cores with)
    free_cores: int
    parts: int  # parts left to write

    @property
    def note(self) -> str | None:
        """One line saying that fewer workers run than were asked for, and why; None when all of them run."""
        if self.workers >= self.requested:
            return None
        return (
            f"running {self.workers} of the {self.requested} workers asked for (free cores: {self.free_cores}, "
            f"parts to write: {self.parts}, video encoder threads per worker: {self.encoder_threads or 'codec default'})"
        )


def plan_workers(requested: int, parts: int, cores: int | None = None) -> WorkerPlan:
    """The workers for `parts` parts when `requested` were asked for: at most one per free core (`cores`, by default
    `free_cores()`) and one per part; with more than one, each encoder gets its share of the free cores."""
    cores = free_cores() if cores is None else cores
    workers = max(1, min(requested, cores, parts))
    return WorkerPlan(requested, workers, max(1, cores // workers) if workers > 1 else None, cores, parts)


def run_parts(
    source: Source, specs: list[PartSpec], workers: int, progress: bool = True
) -> tuple[list[dict], WorkerPlan]:
    """Write every part of `specs` that is not complete yet; returns all part summaries in part order, and the
    worker plan it ran with (`plan_workers`; its note, if any, is printed to stderr)."""
    from tqdm import tqdm

    summaries: dict[int, dict] = {}
    todo = []
    for spec in specs:
        if spec.summary_file.is_file():
            summaries[spec.index] = json.loads(spec.summary_file.read_text())
        else:
            todo.append(spec)
    plan = plan_workers(workers, len(todo)) if workers > 1 and todo else WorkerPlan(1, 1, None, 0, len(todo))
    if plan.note:
        print(plan.note, file=sys.stderr)
    total = sum(len(s.items) for s in specs)
    bar = tqdm(
        total=total,
        initial=total - sum(len(s.items) for s in todo),
        unit="item",
        desc=f"convert {type(source).name}",
        disable=not progress,
    )
    if plan.workers == 1:
        for spec in todo:
            summaries[spec.index] = write_part(source, spec, on_item=lambda: bar.update(1))
    else:
        summaries.update(_run_parts_in_workers(source, todo, plan, bar))
    bar.close()
    return [summaries[spec.index] for spec in specs], plan


# The source and the progress queue of a worker process, set once when the pool starts it.
_worker_source: Source | None = None
_worker_progress = None
_worker_encoder_threads: int | None = None


def _init_worker(source: Source, progress_queue, encoder_threads: int | None) -> None:
    global _worker_source, _worker_progress, _worker_encoder_threads
    _worker_source, _worker_progress, _worker_encoder_threads = source, progress_queue, encoder_threads


def _write_part_in_worker(spec: PartSpec) -> dict:
    return write_part(
        _worker_source,
        spec,
        on_item=lambda: _worker_progress.put(1),
        in_worker=True,
        encoder_threads=_worker_encoder_threads,
    )


def _run_parts_in_workers(source: Source, todo: list[PartSpec], plan: WorkerPlan, bar) -> dict[int, dict]:
    import queue
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    progress = spawn_context().Queue()  # handed to the workers at start-up (no manager process to outlive us)
    with spawn_pool(plan.workers, _init_worker, (source, progress, plan.encoder_threads)) as pool:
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
