"""The answers of a study, in SQLite: durable the moment the server acknowledges them.

Every write is its own `BEGIN IMMEDIATE ... COMMIT` transaction in WAL mode with `synchronous=FULL`, so a
committed answer survives the process being killed (SIGKILL) or the machine losing power; the server replies
only after the commit. The primary key (worker, question) makes a second answer to the same question a no-op:
the first answer counts, once.

The store also binds answers to questions: `serve_next` records when a worker's next question was first
served, and `record` accepts an answer only to that question, no sooner than `shortest_answer_s` after it was
served, storing the time from serving to answering as measured here (`elapsed_ms`).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import secrets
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
    elapsed_ms INTEGER,                    -- from first serving the question to the answer, on the server
    PRIMARY KEY (worker_id, question_id)
);
CREATE TABLE IF NOT EXISTS served (
    worker_id TEXT NOT NULL REFERENCES workers (worker_id),
    question_id TEXT NOT NULL,
    served_at REAL NOT NULL,               -- the first time the question was served to the worker
    times INTEGER NOT NULL,                -- how often it was served (more than once: the page was reloaded)
    PRIMARY KEY (worker_id, question_id)
);
CREATE TABLE IF NOT EXISTS settings (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""
COMPLETION_SECRET = "completion_secret"
COMPLETION_CODE_CHARS = 12


class AnswerRefused(Exception):
    """An answer the worker was not asked (yet): another question than the one served, or sent too soon."""


@dataclass(frozen=True)
class Served:
    """The worker's next question as `serve_next` served it (`question_id` None when every one is answered)."""

    question_id: str | None
    answered: int
    times: int = 0

    @property
    def done(self) -> bool:
        """Every question of the worker's order is answered."""
        return self.question_id is None


@dataclass(frozen=True)
class Answer:
    """One stored answer."""

    worker_id: str
    question_id: str
    choice: str
    chosen_model: str
    response_ms: int | None
    answered_at: float
    elapsed_ms: int | None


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
        """Create the tables and the completion-code secret (idempotent; a database of an older study gains the
        new column and tables) and switch the file to write-ahead logging."""
        with self._connect() as connection:
            connection.execute("PRAGMA journal_mode = WAL")
            connection.executescript(SCHEMA)
            columns = {row[1] for row in connection.execute("PRAGMA table_info(answers)")}
            if "elapsed_ms" not in columns:
                connection.execute("ALTER TABLE answers ADD COLUMN elapsed_ms INTEGER")
            connection.execute(
                "INSERT INTO settings (key, value) VALUES (?, ?) ON CONFLICT (key) DO NOTHING",
                (COMPLETION_SECRET, secrets.token_hex(32)),
            )

    def completion_code(self, worker_id: str) -> str:
        """The worker's completion code for a crowd platform: an HMAC of the worker id with this study's secret,
        so a code cannot be made without the server and the report can check each one."""
        with self._connect() as connection:
            row = connection.execute("SELECT value FROM settings WHERE key = ?", (COMPLETION_SECRET,)).fetchone()
        if row is None:
            raise sqlite3.DatabaseError("no completion secret (the database was not initialized)")
        digest = hmac.new(bytes.fromhex(row[0]), worker_id.encode(), hashlib.sha256).hexdigest()
        return digest[:COMPLETION_CODE_CHARS].upper()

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

    def serve_next(self, worker_id: str, order: list[str]) -> Served:
        """Serve the worker's first unanswered question of `order`: remember when it was first served and how
        often (the worker must exist, `worker_order`)."""
        with self._transaction() as connection:
            answered = self._answered_ids(connection, worker_id)
            question_id = next((q for q in order if q not in answered), None)
            if question_id is None:
                return Served(None, len(answered))
            connection.execute(
                "INSERT INTO served (worker_id, question_id, served_at, times) VALUES (?, ?, ?, 1) "
                "ON CONFLICT (worker_id, question_id) DO UPDATE SET times = times + 1",
                (worker_id, question_id, time.time()),
            )
            (times,) = connection.execute(
                "SELECT times FROM served WHERE worker_id = ? AND question_id = ?", (worker_id, question_id)
            ).fetchone()
            return Served(question_id, len(answered), times)

    @staticmethod
    def _answered_ids(connection, worker_id: str) -> set[str]:
        rows = connection.execute("SELECT question_id FROM answers WHERE worker_id = ?", (worker_id,))
        return {row[0] for row in rows}

    def record(
        self,
        worker_id: str,
        question_id: str,
        choice: str,
        chosen_model: str,
        response_ms: int | None,
        order: list[str],
        shortest_answer_s: float = 0.0,
    ) -> tuple[bool, str]:
        """Store an answer durably; returns (newly recorded, the stored choice). A repeat changes nothing.

        A new answer must be to the question `serve_next` served last (the first unanswered one of the worker's
        `order`), at least `shortest_answer_s` after it was first served unless it was served again (a reload, which
        shows no goals); otherwise AnswerRefused."""
        now = time.time()
        with self._transaction() as connection:
            stored = connection.execute(
                "SELECT choice FROM answers WHERE worker_id = ? AND question_id = ?", (worker_id, question_id)
            ).fetchone()
            if stored is not None:
                return False, stored[0]
            answered = self._answered_ids(connection, worker_id)
            current = next((q for q in order if q not in answered), None)
            served = connection.execute(
                "SELECT served_at, times FROM served WHERE worker_id = ? AND question_id = ?", (worker_id, question_id)
            ).fetchone()
            if question_id != current or served is None:
                raise AnswerRefused(
                    f"question {question_id} was not served to worker {worker_id} as their next question; "
                    "ask for the next question again"
                )
            elapsed = now - served[0]
            # A question served again (a reload) shows no goals, so its answer may come at once: it is kept with its
            # measured time, and the report shows who answered how fast.
            if served[1] == 1 and elapsed < shortest_answer_s:
                raise AnswerRefused(
                    f"answer to {question_id} came {elapsed:.2f} s after it was served, sooner than the "
                    f"{shortest_answer_s:.2f} s the scene and the goals are shown"
                )
            connection.execute(
                "INSERT INTO answers (worker_id, question_id, choice, chosen_model, response_ms, answered_at, "
                "elapsed_ms) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (worker_id, question_id, choice, chosen_model, response_ms, now, round(1000 * elapsed)),
            )
            return True, choice

    def answers(self) -> list[Answer]:
        """Every stored answer, in the order they were given (`elapsed_ms` None in a database from before the
        server measured it)."""
        with self._connect() as connection:
            columns = {row[1] for row in connection.execute("PRAGMA table_info(answers)")}
            elapsed = "elapsed_ms" if "elapsed_ms" in columns else "NULL"
            rows = connection.execute(
                f"SELECT worker_id, question_id, choice, chosen_model, response_ms, answered_at, {elapsed} "
                "FROM answers ORDER BY answered_at, rowid"
            ).fetchall()
        return [Answer(*row) for row in rows]

    def workers(self) -> list[str]:
        """Every worker that has started, in the order they started."""
        with self._connect() as connection:
            return [row[0] for row in connection.execute("SELECT worker_id FROM workers ORDER BY started_at, rowid")]
