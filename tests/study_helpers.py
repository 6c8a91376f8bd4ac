"""Shared by the study tests: a toy affordance policy, a folder of scenes, a study, a server subprocess."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

REPO = Path(__file__).resolve().parents[1]
TINY = dict(
    image_size=32,
    vq_hidden_channels=16,
    vq_res_channels=8,
    codebook_size=32,
    codebook_dim=8,
    prior_n_layer=2,
    prior_n_embd=32,
    prior_n_head=2,
    prior_ffn_dim=64,
)


def make_tiny_policy(folder: Path) -> Path:
    """An untrained toy-size affordance policy saved with `save_pretrained` (a real checkpoint folder)."""
    import torch

    from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy

    torch.manual_seed(0)
    AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="prior", **TINY)).save_pretrained(folder)
    return folder


def make_scene_folder(folder: Path, count: int = 3) -> Path:
    """`count` non-square scene PNGs (a red block in a different place each) for `--scenes`."""
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(count):
        image = np.full((40, 56, 3), (190, 170, 140), np.uint8)
        image[5 + 6 * i : 15 + 6 * i, 20:30] = (220, 40, 40)
        Image.fromarray(image).save(folder / f"scene_{i}.png")
    return folder


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ServerProcess:
    """`affordhub study serve STUDY [ARGS]` in a subprocess on 127.0.0.1:port, killable with SIGKILL."""

    def __init__(self, study: Path, port: int, log: Path, args: tuple[str, ...] = ()):
        self.study, self.port, self.log, self.args = study, port, log, args
        self.process: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout: float = 120.0) -> ServerProcess:
        """Start the server and wait until it answers `/api/study`."""
        import httpx

        env = dict(
            os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""), OMP_NUM_THREADS="1"
        )
        with open(self.log, "ab") as log:
            self.process = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "affordhub.cli",
                    "study",
                    "serve",
                    str(self.study),
                    "--port",
                    str(self.port),
                    *self.args,
                ],
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
            )
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"the server exited with {self.process.returncode}: {self.log.read_text()[-2000:]}")
            try:
                if httpx.get(f"{self.url}/api/study", timeout=2).status_code == 200:
                    return self
            except httpx.TransportError:
                time.sleep(0.2)
        raise RuntimeError(f"the server did not come up in {timeout} s: {self.log.read_text()[-2000:]}")

    def ensure_running(self) -> ServerProcess:
        """Start the server unless it is running."""
        if self.process is None or self.process.poll() is not None:
            self.start()
        return self

    def kill(self) -> None:
        """SIGKILL: no shutdown handler runs, nothing is flushed by the server."""
        if self.process and self.process.poll() is None:
            os.kill(self.process.pid, signal.SIGKILL)
            self.process.wait()


def answer_in_order(store, study, worker_id: str, choices: dict[str, str]) -> None:
    """Record `worker_id`'s answers (question id -> side) through the store as the server does: the worker's
    order is the study's question order, each question served before it is answered."""
    questions = {q.id: q for q in study.questions}
    order = store.worker_order(worker_id, lambda: list(questions))
    for question_id in order:
        if question_id not in choices:
            return
        served = store.serve_next(worker_id, order)
        assert served.question_id == question_id
        choice = choices[question_id]
        store.record(worker_id, question_id, choice, questions[question_id].model_on(choice), 500, order=order)
