"""Join finished datasets into one and publish it: the last steps of a conversion, and all of `merge`.

A conversion joins its parts in part order into `OUT/.affordhub_work/assembled.tmp/` (lerobot's
`aggregate_datasets`, or a copy of a single part), which also receives the provenance table, the conversion
report and the dataset card, and is renamed to `assembled/`; its entries are then moved into OUT and the
work folder is removed. Every step is either atomic or redone on resume. `merge` joins whole datasets with
the same `join_datasets` / `write_provenance` / `finish_dataset`.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import json
import os
import shutil
import time
import types
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

from dataset_builders.conversion import PROVENANCE_FILE, REPORT_FILE, ConversionReport, json_default


def join_datasets(
    roots: Sequence[Path], repo_id: str, staging: Path, *, copy_single: bool = False, progress: bool = True
) -> None:
    """Join the LeRobot datasets at `roots`, in order, into the new folder `staging` with lerobot's
    `aggregate_datasets` (ValueError or KeyError for datasets that do not fit together); none gives an empty
    folder.

    `copy_single`: one dataset is copied as it is (a conversion's only part) instead of rewritten by
    `aggregate_datasets`, which recomputes its per-episode statistics. `progress=False` silences its bars.
    """
    if copy_single and len(roots) == 1:
        shutil.copytree(roots[0], staging)
    elif roots:
        from lerobot.datasets.aggregate import aggregate_datasets

        with contextlib.nullcontext() if progress else _aggregate_bars_off():
            aggregate_datasets([repo_id] * len(roots), repo_id, roots=list(roots), aggr_root=staging)
    else:
        staging.mkdir(parents=True)


@contextlib.contextmanager
def _aggregate_bars_off() -> Iterator[None]:
    """Silence `aggregate_datasets`' own bars and the `datasets` library's bars ("Map", "Generating train split")
    while it runs.

    lerobot takes no switch for them, and `datasets.disable_progress_bars()` does not last: lerobot's parquet
    reader switches the bars back on after each file. So its module's `tqdm` is swapped for one whose bars are
    disabled, and the `datasets` bars' own check answers "disabled" until the join is done.
    """
    import lerobot.datasets.aggregate as aggregate
    import tqdm

    datasets_bars = importlib.import_module("datasets.utils.tqdm")  # the module (`datasets.utils.tqdm` is a class)
    saved = aggregate.tqdm, datasets_bars.are_progress_bars_disabled
    aggregate.tqdm = types.SimpleNamespace(tqdm=functools.partial(tqdm.tqdm, disable=True))
    datasets_bars.are_progress_bars_disabled = lambda: True
    try:
        yield
    finally:
        aggregate.tqdm, datasets_bars.are_progress_bars_disabled = saved


def write_provenance(root: Path, rows: Iterable[dict]) -> None:
    """Write `root/meta/provenance.jsonl`: one JSON row per episode, each with its dataset `episode_index`."""
    meta = root / "meta"
    meta.mkdir(parents=True, exist_ok=True)
    with (meta / PROVENANCE_FILE).open("w") as handle:
        for row in rows:
            handle.write(json.dumps(row, default=json_default) + "\n")


def finish_dataset(root: Path, report: ConversionReport, started: float) -> None:
    """Stamp `report` with its duration and finish time, save it in `root/meta/`, and write the dataset card
    when the dataset holds an episode."""
    from dataset_builders.card import write_dataset_card

    report.elapsed_s = round(time.time() - started, 3)
    report.finished_at = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    report.save(root / "meta" / REPORT_FILE)
    if report.episodes_written:
        write_dataset_card(root, report)


def assemble_parts(
    work: Path, summaries: list[dict], report: ConversionReport, started: float, progress: bool = True
) -> None:
    """Join the finished parts into `work/assembled` with its provenance, report and card (one atomic rename);
    `progress=False` silences lerobot's bars while it joins them."""
    staging = work / "assembled.tmp"
    shutil.rmtree(staging, ignore_errors=True)
    written = [s for s in summaries if s["records"]]
    report.skipped = [entry for s in summaries for entry in s["skipped"]]
    report.episodes_written = sum(len(s["records"]) for s in written)
    report.frames_written = sum(s["frames"] for s in written)
    parts = [work / "parts" / f"part-{s['index']:05d}" / "dataset" for s in written]
    join_datasets(parts, report.repo_id, staging, copy_single=True, progress=progress)
    records = [record for s in written for record in s["records"]]
    # the dataset's episode index wins over a source's own (simdata's metadata has its episode number)
    write_provenance(
        staging, ({"episode_index": i, **record, **{"episode_index": i}} for i, record in enumerate(records))
    )
    finish_dataset(staging, report, started)
    os.replace(staging, work / "assembled")


def publish(work: Path, out: Path) -> None:
    """Move the assembled dataset's entries into OUT (each move is atomic; a resume finishes the rest)."""
    assembled = work / "assembled"
    for entry in sorted(assembled.iterdir()):
        target = out / entry.name
        if target.is_symlink():  # never delete through a link left in OUT
            target.unlink()
        elif target.is_dir():
            shutil.rmtree(target)
        os.replace(entry, target)
    shutil.rmtree(work)
