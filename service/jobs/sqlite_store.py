"""Job records in one SQLite file (WAL mode) under ``FORCEGRASP_DATA_DIR``: shared by the API and
worker processes of one machine."""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from forcegrasp.service.jobs.base import (
    CANCELLED,
    FAILED,
    FINISHED,
    QUEUED,
    RUNNING,
    SUCCEEDED,
    Doc,
    JobRecord,
)
from forcegrasp.service.jobs.base import RECORD_FIELDS as _COLS

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    params TEXT NOT NULL,
    status TEXT NOT NULL,
    progress REAL NOT NULL DEFAULT 0,
    error TEXT,
    result TEXT,
    attempts INTEGER NOT NULL DEFAULT 0,
    max_attempts INTEGER NOT NULL,
    created_at REAL NOT NULL,
    enqueued_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL,
    lease_expires_at REAL,
    worker_id TEXT
);
CREATE INDEX IF NOT EXISTS jobs_status ON jobs(status, lease_expires_at);
CREATE INDEX IF NOT EXISTS jobs_created ON jobs(created_at);
CREATE TABLE IF NOT EXISTS payloads (id TEXT PRIMARY KEY, data BLOB NOT NULL);
"""


class SQLiteJobStore:
    """Job records in one SQLite file (WAL mode): safe across the API and worker processes."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._local = threading.local()
        self._conn().executescript(_SCHEMA)

    def _conn(self) -> sqlite3.Connection:
        conn = getattr(self._local, "conn", None)
        if conn is None:
            conn = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
            self._local.conn = conn
        return conn

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        c = self._conn()
        c.execute("BEGIN IMMEDIATE")
        try:
            yield c
        except BaseException:
            c.execute("ROLLBACK")
            raise
        else:
            c.execute("COMMIT")

    @staticmethod
    def _row(row: tuple[Any, ...] | None) -> JobRecord | None:
        if row is None:
            return None
        d = dict(zip(_COLS, row, strict=True))
        for k in ("params", "error", "result"):
            d[k] = json.loads(d[k]) if d[k] is not None else None
        return JobRecord(**d)

    def create(self, job: JobRecord, payload: bytes) -> None:
        vals = [getattr(job, k) for k in _COLS]
        for i, k in enumerate(_COLS):
            if k in ("params", "error", "result") and vals[i] is not None:
                vals[i] = json.dumps(vals[i])
        with self._tx() as c:
            c.execute("INSERT INTO payloads (id, data) VALUES (?, ?)", (job.id, payload))
            c.execute(
                f"INSERT INTO jobs ({', '.join(_COLS)}) VALUES ({', '.join('?' * len(_COLS))})",
                vals,
            )

    def get(self, job_id: str) -> JobRecord | None:
        cur = self._conn().execute(f"SELECT {', '.join(_COLS)} FROM jobs WHERE id = ?", (job_id,))
        return self._row(cur.fetchone())

    def payload(self, job_id: str) -> bytes | None:
        row = self._conn().execute("SELECT data FROM payloads WHERE id = ?", (job_id,)).fetchone()
        return bytes(row[0]) if row else None

    def _select(self, tail: str, args: tuple[Any, ...]) -> list[JobRecord]:
        """The records of ``SELECT <columns> FROM jobs<tail>`` (``tail``: WHERE / ORDER / LIMIT)."""
        rows = self._conn().execute(f"SELECT {', '.join(_COLS)} FROM jobs{tail}", args).fetchall()
        return [r for r in map(self._row, rows) if r is not None]

    def list_jobs(self, limit: int = 100, status: str | None = None) -> list[JobRecord]:
        tail = ""
        args: tuple[Any, ...] = ()
        if status:
            tail += " WHERE status = ?"
            args = (status,)
        tail += " ORDER BY created_at DESC LIMIT ?"
        return self._select(tail, (*args, int(limit)))

    def count_active(self) -> int:
        row = (
            self._conn()
            .execute("SELECT COUNT(*) FROM jobs WHERE status IN (?, ?)", (QUEUED, RUNNING))
            .fetchone()
        )
        return int(row[0])

    def _update(self, sql: str, args: tuple[Any, ...]) -> bool:
        with self._tx() as c:
            return c.execute(sql, args).rowcount == 1

    def claim(self, job_id: str, worker_id: str, lease_s: float) -> JobRecord | None:
        now = time.time()
        ok = self._update(
            "UPDATE jobs SET status = ?, attempts = attempts + 1, started_at = ?, worker_id = ?,"
            " lease_expires_at = ? WHERE id = ? AND status = ?",
            (RUNNING, now, worker_id, now + lease_s, job_id, QUEUED),
        )
        return self.get(job_id) if ok else None

    def heartbeat(
        self, job_id: str, worker_id: str, lease_s: float, progress: float | None = None
    ) -> bool:
        now = time.time()
        if progress is None:
            return self._update(
                "UPDATE jobs SET lease_expires_at = ? WHERE id = ? AND status = ? AND worker_id = ?",
                (now + lease_s, job_id, RUNNING, worker_id),
            )
        return self._update(
            "UPDATE jobs SET lease_expires_at = ?, progress = ? "
            "WHERE id = ? AND status = ? AND worker_id = ?",
            (now + lease_s, float(progress), job_id, RUNNING, worker_id),
        )

    def finish(
        self, job_id: str, worker_id: str, status: str, result: Doc = None, error: Doc = None
    ) -> bool:
        progress = 1.0 if status == SUCCEEDED else None
        with self._tx() as c:
            ok = (
                c.execute(
                    "UPDATE jobs SET status = ?, result = ?, error = ?, finished_at = ?,"
                    " lease_expires_at = NULL, progress = COALESCE(?, progress)"
                    " WHERE id = ? AND status = ? AND worker_id = ?",
                    (
                        status,
                        json.dumps(result) if result is not None else None,
                        json.dumps(error) if error is not None else None,
                        time.time(),
                        progress,
                        job_id,
                        RUNNING,
                        worker_id,
                    ),
                ).rowcount
                == 1
            )
            if ok:
                c.execute("DELETE FROM payloads WHERE id = ?", (job_id,))
        return ok

    def cancel(self, job_id: str) -> JobRecord | None:
        with self._tx() as c:
            n = c.execute(
                "UPDATE jobs SET status = ?, finished_at = ?, lease_expires_at = NULL,"
                " error = ? WHERE id = ? AND status IN (?, ?)",
                (
                    CANCELLED,
                    time.time(),
                    json.dumps({"code": "cancelled", "message": "cancelled by the client"}),
                    job_id,
                    QUEUED,
                    RUNNING,
                ),
            ).rowcount
            if n:
                c.execute("DELETE FROM payloads WHERE id = ?", (job_id,))
        return self.get(job_id)

    def expired(self, now: float) -> list[JobRecord]:
        return self._select(" WHERE status = ? AND lease_expires_at < ?", (RUNNING, now))

    def requeue_expired(self, job_id: str, attempts: int, now: float) -> bool:
        return self._update(
            "UPDATE jobs SET status = ?, worker_id = NULL, lease_expires_at = NULL, enqueued_at = ?"
            " WHERE id = ? AND status = ? AND attempts = ? AND lease_expires_at < ?",
            (QUEUED, now, job_id, RUNNING, attempts, now),
        )

    def fail_expired(self, job_id: str, attempts: int, now: float, error: dict[str, Any]) -> bool:
        with self._tx() as c:
            ok = (
                c.execute(
                    "UPDATE jobs SET status = ?, error = ?, finished_at = ?, lease_expires_at = NULL"
                    " WHERE id = ? AND status = ? AND attempts = ? AND lease_expires_at < ?",
                    (FAILED, json.dumps(error), now, job_id, RUNNING, attempts, now),
                ).rowcount
                == 1
            )
            if ok:
                c.execute("DELETE FROM payloads WHERE id = ?", (job_id,))
        return ok

    def stale_queued(self, older_than: float) -> list[JobRecord]:
        return self._select(" WHERE status = ? AND enqueued_at < ?", (QUEUED, older_than))

    def touch_enqueued(self, job_id: str, now: float) -> bool:
        return self._update(
            "UPDATE jobs SET enqueued_at = ? WHERE id = ? AND status = ?", (now, job_id, QUEUED)
        )

    def purge_finished(self, before: float) -> int:
        with self._tx() as c:
            return c.execute(
                f"DELETE FROM jobs WHERE status IN ({', '.join('?' * len(FINISHED))})"
                " AND finished_at < ?",
                (*FINISHED, before),
            ).rowcount

    def ping(self) -> bool:
        try:
            self._conn().execute("SELECT 1").fetchone()
            return True
        except sqlite3.Error:
            return False

    def close(self) -> None:
        conn = getattr(self._local, "conn", None)
        if conn is not None:
            conn.close()
            self._local.conn = None
