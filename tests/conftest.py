"""Shared test settings: never reach a hub, render MuJoCo headless."""

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest


@pytest.fixture(autouse=True)
def _restore_torch_threads():
    """Some code under test calls torch.set_num_threads(1) in-process; restore the count afterwards so
    results compared across processes (same seed, same thread count) do not depend on test order."""
    import torch

    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)
