"""The answers of a study, in SQLite: durable the moment the server acknowledges them.

Every write is its own `BEGIN IMMEDIATE ... COMMIT` transaction in WAL mode with `synchronous=FULL`, so a
committed answer survives the process being killed (SIGKILL) or the machine losing power; the server replies
only after the commit. The primary key (worker, question) makes a second answer to the same question a no-op:
the first answer counts, once.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Callable
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path

SCHEMA = """
CREATE TABLE IF NOT EXISTS workers (
    worker_id TEXT PRIMARY KEY,
    question_order TEXT NOT NULL,          -- JSON list of question ids, this worker's own order
    started_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS answers (
    worker_id TEXT NOT NULL REFERENCES workers (worker_id),
    question_id TEXT NOT NULL,
    choice TEXT NOT NULL CHECK (choice IN ('left', 'right')),
    chosen_model TEXT NOT NULL,
    response_ms INTEGER,                   -- from the moment the choice was enabled to the click / key press
    answered_at REAL NOT NULL,
    PRIMARY KEY (worker_id, question_id)
);
"""


@dataclass(frozen=True)
class Answer:
    """One stored answer."""

    worker_id: str
    question_id: str
    choice: str
    chosen_model: str
    response_ms: int | None
    answered_at: float


class AnswerStore:
    """The `answers.sqlite` of a study. Safe to use from several threads and processes (one connection per call)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    @contextmanager
    def _connect(self):
        with closing(sqlite3.connect(self.path, timeout=30, isolation_level=None)) as connection:
            connection.execute("PRAGMA synchronous = FULL")
            connection.execute("PRAGMA foreign_keys = ON")
            yield connection

    @contextmanager
    def _transaction(self):
        with self._connect() as connection:
            connection.execute("BEGIN IMMEDIATE")
            try:
                yield connection
            except BaseException:
                connection.execute("ROLLBACK")
                raise
            connection.execute("COMMIT")

    def initialize(self) -> None:
        """Create the tables (idempotent) and switch the file to write-ahead logging."""
        with self._connect() as connection:
            connection.execute("PRAGMA journal_mode = WAL")
            connection.executescript(SCHEMA)

    def worker_order(self, worker_id: str, make_order: Callable[[], list[str]]) -> list[str]:
        """The worker's question order, stored on first use (`make_order()`), the same ever after."""
        with self._transaction() as connection:
            row = connection.execute("SELECT question_order FROM workers WHERE worker_id = ?", (worker_id,)).fetchone()
            if row is not None:
                return json.loads(row[0])
            order = make_order()
            connection.execute(
                "INSERT INTO workers (worker_id, question_order, started_at) VALUES (?, ?, ?)",
                (worker_id, json.dumps(order), time.time()),
            )
            return order

    def answered(self, worker_id: str) -> dict[str, str]:
        """question id -> choice, for every question this worker has answered."""
        with self._connect() as connection:
            rows = connection.execute("SELECT question_id, choice FROM answers WHERE worker_id = ?", (worker_id,))
            return dict(rows.fetchall())

    def record(
        self, worker_id: str, question_id: str, choice: str, chosen_model: str, response_ms: int | None
    ) -> tuple[bool, str]:
        """Store an answer durably; returns (newly recorded, the stored choice). A repeat changes nothing."""
        with self._transaction() as connection:
            cursor = connection.execute(
                "INSERT INTO answers (worker_id, question_id, choice, chosen_model, response_ms, answered_at) "
                "VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT (worker_id, question_id) DO NOTHING",
                (worker_id, question_id, choice, chosen_model, response_ms, time.time()),
            )
            if cursor.rowcount == 1:
                return True, choice
            stored = connection.execute(
                "SELECT choice FROM answers WHERE worker_id = ? AND question_id = ?", (worker_id, question_id)
            ).fetchone()
            return False, stored[0]

    def answers(self) -> list[Answer]:
        """Every stored answer, in the order they were given."""
        with self._connect() as connection:
            rows = connection.execute(
                "SELECT worker_id, question_id, choice, chosen_model, response_ms, answered_at "
                "FROM answers ORDER BY answered_at, rowid"
            ).fetchall()
        return [Answer(*row) for row in rows]

    def workers(self) -> list[str]:
        """Every worker that has started, in the order they started."""
        with self._connect() as connection:
            return [row[0] for row in connection.execute("SELECT worker_id FROM workers ORDER BY started_at, rowid")]
