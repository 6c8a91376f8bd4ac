"""Shared test settings: never reach a hub, render MuJoCo headless, one OpenMP thread per process.

Many tests start worker processes or CLIs beside the test process; with more busy processes than cores,
OpenMP threads spin-wait on each other and torch training runs tens of times slower, so every process
(subprocesses inherit the environment) uses one thread.
"""

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import pytest


@pytest.fixture(autouse=True)
def _restore_torch_threads():
    """Some code under test calls torch.set_num_threads(1) in-process; restore the count afterwards so
    results compared across processes (same seed, same thread count) do not depend on test order."""
    import torch

    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)
