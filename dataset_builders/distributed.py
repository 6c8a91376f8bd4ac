"""Conversion across processes or Slurm nodes as a datatrove pipeline, LeRobot's own porting engine.

The pattern of lerobot's `examples/port_datasets/` (`slurm_port_shards.py`, `slurm_aggregate_shards.py`),
on the shared writer:

1. Stage `convert` has K datatrove tasks. Rank r converts the contiguous shard r of K of the work items
   with `dataset_builders.writer.convert(..., num_shards=K, shard_index=r, resume=True)` into its own
   dataset `OUT/.affordhub_work/shards/shard-0000r-of-0000K/`: the same code path as
   `affordhub convert --num-shards K --shard-index r`, so a rank killed mid-way resumes part by part,
   and a finished shard returns at once. datatrove marks each finished rank in its completions folder
   and skips it when the pipeline is launched again.
2. Stage `aggregate` (one task, depending on every rank of stage 1) joins the shards in rank order with
   `dataset_builders.merge.merge_datasets` (lerobot's `aggregate_datasets`, the provenance tables, the
   merged conversion report and the dataset card, as `affordhub merge` does), moves the result into
   OUT and deletes the shards. Each of its steps is atomic or redone when relaunched.

The datatrove logs (per-task logs, stats, completions, Slurm output) stay in `OUT/.affordhub_work/logs/`;
`OUT/.affordhub_work/pipeline.json` records what the pipeline converts, so a relaunch with other
options is refused.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from datatrove.pipeline.base import PipelineStep

from affordhub.utils.files import write_json_atomic
from affordhub.utils.threads import usable_cores
from dataset_builders.base import Source
from dataset_builders.conversion import (
    MAX_CPUS_PER_TASK,
    MAX_TASKS,
    MAX_WORKERS,
    REPORT_FILE,
    WORK_DIR,
    ConversionError,
    ConversionReport,
    ConvertOptions,
)
from dataset_builders.parts import quiet_libraries
from dataset_builders.planning import contiguous_shard, conversion_fingerprint, listed_items, prepare_out
from dataset_builders.workers import WorkerPlan, plan_workers
from dataset_builders.writer import convert

PIPELINE_FILE = "pipeline.json"


@dataclass
class ExecutorOptions:
    """How the datatrove pipeline runs: `executor` local or slurm, `tasks` ranks, `workers` ranks at once.

    `workers` None: one rank per CPU core at once (local), no cap on running array tasks (slurm). The other fields
    are the Slurm knobs of `SlurmPipelineExecutor`; `logs_dir` (default `OUT/.affordhub_work/logs/slurm`)
    receives Slurm's own output files, `env_command` runs before each task (default: put this Python's
    `bin/` first on PATH, where `launch_pickled_pipeline` is).
    """

    executor: Literal["local", "slurm"] = "local"
    tasks: int = 1
    workers: int | None = None
    partition: str | None = None
    time: str = "08:00:00"
    cpus_per_task: int = 2
    mem_per_cpu: str = "2G"
    qos: str | None = None
    job_name: str | None = None
    logs_dir: Path | None = None
    sbatch_args: dict[str, str] = field(default_factory=dict)
    env_command: str | None = None

    def validate(self) -> None:
        """Raise ConversionError for values no pipeline can use."""
        problems = []
        if self.executor not in ("local", "slurm"):
            problems.append(f"--executor must be local or slurm, got {self.executor!r}")
        if not 1 <= self.tasks <= MAX_TASKS:
            problems.append(f"--tasks must be in [1, {MAX_TASKS}], got {self.tasks}")
        if self.workers is not None and self.workers < 1:
            problems.append(f"--workers must be at least 1, got {self.workers}")
        if self.executor == "local" and self.workers is not None and self.workers > MAX_WORKERS:
            problems.append(f"--workers must be in [1, {MAX_WORKERS}] with --executor local, got {self.workers}")
        if self.executor == "slurm" and not self.partition:
            problems.append("--executor slurm needs --partition")
        if not 1 <= self.cpus_per_task <= MAX_CPUS_PER_TASK:
            problems.append(f"--cpus-per-task must be in [1, {MAX_CPUS_PER_TASK}], got {self.cpus_per_task}")
        if problems:
            raise ConversionError("; ".join(problems))


@dataclass
class SlurmSubmission:
    """What `run_pipeline` submitted with `--executor slurm` (job id None: that stage was already complete)."""

    out: Path
    convert_job: str | None
    aggregate_job: str | None
    logs: Path


def shard_dir(out: Path, rank: int, tasks: int) -> Path:
    """Where rank `rank` of `tasks` writes its shard dataset."""
    return Path(out) / WORK_DIR / "shards" / f"shard-{rank:05d}-of-{tasks:05d}"


def rank_options(options: ConvertOptions, rank: int, tasks: int, repo_id: str) -> ConvertOptions:
    """The writer options of one rank: shard `rank` of `tasks`, resumable, one process, no bar, no upload."""
    return dataclasses.replace(
        options,
        num_shards=tasks,
        shard_index=rank,
        resume=True,
        overwrite=False,
        workers=1,
        progress=False,
        push_to_hub=False,
        repo_id=repo_id,
    )


class ConvertShard(PipelineStep):
    """Stage 1: rank r of K converts shard r of the work items with the resumable writer."""

    name = "convert shard"
    type = "affordhub"

    def __init__(self, source: Source, out: Path, options: ConvertOptions, repo_id: str):
        super().__init__()
        self.source, self.out, self.options, self.repo_id = source, Path(out), options, repo_id

    def run(self, data=None, rank: int = 0, world_size: int = 1):
        """Write (or finish, or find finished) shard `rank` of `world_size`."""
        with self.track_time(unit="shard"):
            report = convert(
                self.source,
                shard_dir(self.out, rank, world_size),
                rank_options(self.options, rank, world_size, self.repo_id),
            )
        self.stat_update("episodes", value=report.episodes_written)
        self.stat_update("frames", value=report.frames_written)
        self.stat_update("skipped", value=len(report.skipped))
        return None


class AggregateShards(PipelineStep):
    """Stage 2 (one task): join the K shards in rank order into OUT; see `aggregate_shards`."""

    name = "aggregate shards"
    type = "affordhub"

    def __init__(self, out: Path, tasks: int, repo_id: str):
        super().__init__()
        self.out, self.tasks, self.repo_id = Path(out), tasks, repo_id

    def run(self, data=None, rank: int = 0, world_size: int = 1):
        """Aggregate on rank 0 (the stage has a single task)."""
        if rank == 0:
            quiet_libraries()
            with self.track_time(unit="pipeline"):
                aggregate_shards(self.out, self.tasks, self.repo_id)
        return None


def aggregate_shards(out: Path, tasks: int, repo_id: str) -> ConversionReport:
    """Join shards 0..tasks-1 with `merge_datasets` into `OUT/.affordhub_work/assembled`, move its entries
    into OUT, then delete the shards. A run killed at any step and run again finishes the job."""
    from dataset_builders.merge import merge_datasets

    out = Path(out)
    work = out / WORK_DIR
    assembled = work / "assembled"
    shards = work / "shards"
    if not assembled.is_dir() and shards.is_dir():
        merged = merge_datasets([shard_dir(out, rank, tasks) for rank in range(tasks)], assembled, repo_id=repo_id)
        pipeline = json.loads((work / PIPELINE_FILE).read_text())
        merged = dataclasses.replace(
            merged,
            out=str(out),
            elapsed_s=round(time.time() - pipeline["started"], 3),
            workers_used=pipeline.get("workers_used", 1),  # ranks at once (`local_rank_plan`); 1 on Slurm
            workers_note=pipeline.get("workers_note", ""),
        )
        merged.save(assembled / "meta" / REPORT_FILE)
    if assembled.is_dir():
        for entry in sorted(assembled.iterdir()):
            target = out / entry.name
            if target.is_dir():
                shutil.rmtree(target)
            os.replace(entry, target)
        shutil.rmtree(shards, ignore_errors=True)
        assembled.rmdir()
    return ConversionReport.from_dict(json.loads((out / "meta" / REPORT_FILE).read_text()))


def _pipeline_record(source: Source, options: ConvertOptions, tasks: int) -> dict:
    unsharded = dataclasses.replace(options, num_shards=1, shard_index=0)
    return {"fingerprint": conversion_fingerprint(source, unsharded), "tasks": tasks}


def _prepare_pipeline(
    source: Source, out: Path, options: ConvertOptions, executor: ExecutorOptions
) -> tuple[ConversionReport | None, list[str]]:
    """Apply the OUT policy and record the pipeline in `pipeline.json`; returns (the report of a finished
    single-process conversion at OUT or None, the work items after --limit)."""
    options.validate()
    executor.validate()
    if options.num_shards != 1 or options.shard_index != 0:
        raise ConversionError(
            "--num-shards/--shard-index and --executor exclude each other: the executor's ranks are the shards"
        )
    if options.push_to_hub and executor.executor == "slurm":
        raise ConversionError(
            "--push-to-hub runs on this machine: once the Slurm jobs are done, run the same command with --executor local --resume --push-to-hub"
        )
    finished = prepare_out(out, options, source.read_folders())
    if finished is not None:
        return finished, []
    items = listed_items(source, options)
    if executor.tasks > max(1, len(items)):  # each rank beyond the items would start, convert nothing and be joined
        raise ConversionError(
            f"--tasks {executor.tasks} is more than the {len(items)} work items: pass --tasks {max(1, len(items))} or fewer"
        )
    record = _pipeline_record(source, options, executor.tasks)
    path = out / WORK_DIR / PIPELINE_FILE
    if path.is_file():
        saved = json.loads(path.read_text())
        if saved["tasks"] != record["tasks"]:
            raise ConversionError(
                f"cannot resume: the interrupted pipeline has {saved['tasks']} tasks, not {record['tasks']}"
            )
        changed = sorted(k for k in record["fingerprint"] if saved["fingerprint"].get(k) != record["fingerprint"][k])
        if changed:
            raise ConversionError(f"cannot resume: the interrupted pipeline used different {', '.join(changed)}")
    else:
        write_json_atomic(path, {**record, "started": time.time()}, indent=2)
    return None, items


def local_rank_plan(executor: ExecutorOptions) -> WorkerPlan:
    """How many local ranks run at once: `--workers` (default: one per usable core), at most one per free core and
    one per task (`plan_workers`)."""
    return plan_workers(executor.workers or usable_cores(), executor.tasks)


def make_executors(source: Source, out: Path, options: ConvertOptions, executor: ExecutorOptions):
    """The two datatrove executors (convert stage, aggregate stage depending on it), local or Slurm."""
    out = Path(out)
    repo_id = options.repo_id or f"local/{out.resolve().name}"
    logs = out.resolve() / WORK_DIR / "logs"
    convert_step = ConvertShard(source, out.resolve(), options, repo_id)
    aggregate_step = AggregateShards(out.resolve(), executor.tasks, repo_id)
    if executor.executor == "local":
        from datatrove.executor import LocalPipelineExecutor

        converting = LocalPipelineExecutor(
            [convert_step],
            tasks=executor.tasks,
            workers=local_rank_plan(executor).workers,
            logging_dir=str(logs / "convert"),
        )
        aggregating = LocalPipelineExecutor(
            [aggregate_step], tasks=1, workers=1, logging_dir=str(logs / "aggregate"), depends=converting
        )
        return converting, aggregating
    from datatrove.executor.slurm import SlurmPipelineExecutor

    slurm_logs = Path(executor.logs_dir).resolve() if executor.logs_dir else logs / "slurm"
    job_name = executor.job_name or f"affordhub-{type(source).name}"
    common = dict(
        time=executor.time,
        partition=executor.partition,
        cpus_per_task=executor.cpus_per_task,
        qos=executor.qos,
        sbatch_args={"mem-per-cpu": executor.mem_per_cpu, **executor.sbatch_args},
        env_command=executor.env_command or f'export PATH="{Path(sys.executable).parent}:$PATH"',
    )
    converting = SlurmPipelineExecutor(
        [convert_step],
        tasks=executor.tasks,
        workers=executor.workers or -1,
        job_name=f"{job_name}-convert",
        logging_dir=str(logs / "convert"),
        slurm_logs_folder=str(slurm_logs / "convert"),
        **common,
    )
    aggregating = SlurmPipelineExecutor(
        [aggregate_step],
        tasks=1,
        workers=1,
        job_name=f"{job_name}-aggregate",
        depends=converting,
        logging_dir=str(logs / "aggregate"),
        slurm_logs_folder=str(slurm_logs / "aggregate"),
        **common,
    )
    return converting, aggregating


def run_pipeline(
    source: Source, out: Path, options: ConvertOptions, executor: ExecutorOptions
) -> ConversionReport | SlurmSubmission:
    """Convert `source` into `out` as a datatrove pipeline of `executor.tasks` ranks plus one aggregation.

    Local: runs both stages and returns the final report (the same dataset a single-process `convert`
    makes). Slurm: submits both job arrays (the aggregation `afterok` the ranks) and returns their ids.
    Relaunching (with `options.resume`) reruns only the unfinished ranks; a finished pipeline does nothing.
    """
    out = Path(out)
    finished, items = _prepare_pipeline(source, out, options, executor)
    if finished is not None:
        return finished
    converting, aggregating = make_executors(source, out, options, executor)
    if executor.executor == "slurm":
        aggregating.run()  # launches the convert array first, then the aggregation depending on it
        return SlurmSubmission(out, _job_id(converting), _job_id(aggregating), out / WORK_DIR / "logs")
    if not (out / "meta" / REPORT_FILE).is_file():  # a finished pipeline is left as it is
        plan = local_rank_plan(executor)
        if plan.note:
            print(plan.note, file=sys.stderr)
        pipeline_file = out / WORK_DIR / PIPELINE_FILE
        record = {
            **json.loads(pipeline_file.read_text()),
            "workers_used": plan.workers,
            "workers_note": plan.note or "",
        }
        write_json_atomic(pipeline_file, record, indent=2)
    with _ProgressWatcher(
        out, len(items), executor.tasks, f"convert {type(source).name} ({executor.tasks} tasks)", options.progress
    ):
        aggregating.run()  # runs the convert stage first (its unfinished ranks), then the aggregation
    report = ConversionReport.from_dict(json.loads((out / "meta" / REPORT_FILE).read_text()))
    if options.push_to_hub and report.episodes_written:
        from dataset_builders.hub import push_dataset

        push_dataset(out, report.repo_id, private=options.private)
    return report


def _job_id(executor) -> str | None:
    return None if executor.job_id in (None, -1) else str(executor.job_id)


class _ProgressWatcher:
    """A progress bar over all ranks of a local pipeline: counts the items of the parts the ranks finished."""

    def __init__(self, out: Path, total: int, tasks: int, desc: str, enabled: bool):
        self.out, self.total, self.tasks, self.desc, self.enabled = out, total, tasks, desc, enabled
        self.shares = [len(contiguous_shard(list(range(total)), tasks, rank)) for rank in range(tasks)]
        self.stop = threading.Event()

    def done(self) -> int:
        """Items converted so far, from the finished ranks and the finished parts of the others."""
        if (self.out / "meta" / REPORT_FILE).is_file():
            return self.total
        count = 0
        for rank in range(self.tasks):
            shard = shard_dir(self.out, rank, self.tasks)
            if (self.out / WORK_DIR / "logs" / "convert" / "completions" / f"{rank:05d}").is_file() or (
                shard / "meta" / REPORT_FILE
            ).is_file():
                count += self.shares[rank]
                continue
            for part in (shard / WORK_DIR / "parts").glob("part-*[0-9]/part.json"):
                try:
                    count += json.loads(part.read_text())["items"]
                except (OSError, ValueError, KeyError):
                    pass
        return count

    def _watch(self) -> None:
        from tqdm import tqdm

        with tqdm(total=self.total, unit="item", desc=self.desc) as bar:
            while not self.stop.wait(0.5):
                bar.update(self.done() - bar.n)
            bar.update(self.done() - bar.n)

    def __enter__(self):
        if self.enabled:
            self.thread = threading.Thread(target=self._watch, daemon=True)
            self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        if self.enabled:
            self.thread.join()
