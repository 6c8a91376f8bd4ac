"""The process pool of every parallel stage (dataset writing, evaluation, Table II's rows): `spawn`ed workers.

`spawn`, not `fork`: the parent has torch / lerobot threads and possibly a MuJoCo EGL context, which a forked
child does not inherit safely. `workers_ignore_ctrl_c` lets a stage keep Ctrl-C to the parent process;
`exit_with_parent` makes a worker that writes files itself stop when its parent is killed; `one_math_thread` gives
work that runs in the main process what a pool worker has.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any


def spawn_context() -> multiprocessing.context.SpawnContext:
    """The multiprocessing context every affordhub worker process (and its queues) is made with."""
    return multiprocessing.get_context("spawn")


def spawn_pool(
    workers: int, initializer: Callable[..., Any] | None = None, initargs: tuple = ()
) -> ProcessPoolExecutor:
    """A `ProcessPoolExecutor` of up to `workers` spawned processes, each running `initializer(*initargs)` first."""
    return ProcessPoolExecutor(
        max_workers=workers, mp_context=spawn_context(), initializer=initializer, initargs=initargs
    )


def start_all_workers(pool: ProcessPoolExecutor, workers: int) -> None:
    """Start the `workers` processes of a fresh spawned pool now, together.

    A spawned pool starts a process only for a task that finds no idle one, so work handed out a task at a time (a
    first task, then the rest once it is done) would start the others late, their start-up (imports, models) in
    the middle of the work instead of beside the first task.
    """
    for _ in range(workers):
        pool.submit(os.getpid)


def exit_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """In a worker process: exit at once when the process `parent_pid` is gone (a daemon thread polls for it).

    A pool worker otherwise finishes its current task after its parent was killed; one that writes into a run
    folder would then race the run that resumes it.
    """

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


@contextmanager
def workers_ignore_ctrl_c() -> Iterator[None]:
    """Ignore SIGINT while worker processes start (submit the work inside), so they inherit SIG_IGN.

    Ctrl-C then reaches only this process, which can stop queueing work and keep what finished, instead of
    every worker dying with its own traceback.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def one_math_thread() -> Iterator[None]:
    """Run the block with torch on one intra-op thread, as every pool worker runs, and restore the count after.

    A stage that runs in the main process (one worker, or BC beside the exploration workers) gains little from
    torch's threads on its small batches, and beside another stage on the same cores they oversubscribe them
    (`docs/eval.md`, *Workers and threads*). One thread also gives the float reduction order of the workers.
    """
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
