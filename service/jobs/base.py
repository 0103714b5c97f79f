"""The job record, its states and the ``JobStore`` interface that both stores implement.

A worker *claims* a queued job (compare-and-set queued -> running), holds a lease it renews from a
heartbeat thread, and finishes it; every state change is a single compare-and-set, so a duplicate
delivery, a late worker or a cancelled job can never overwrite a newer state.
"""

from __future__ import annotations

import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Protocol

QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED = (
    "queued",
    "running",
    "succeeded",
    "failed",
    "cancelled",
)
FINISHED = (SUCCEEDED, FAILED, CANCELLED)

Doc = dict[str, Any] | None
"""A job's ``result`` or ``error`` (JSON object), or none."""


def new_job_id() -> str:
    return uuid.uuid4().hex


@dataclass
class JobRecord:
    """One job. Times are unix seconds; ``error`` is ``{"code", "message"}`` or None."""

    id: str
    kind: str
    params: dict[str, Any]
    status: str = QUEUED
    progress: float = 0.0
    error: dict[str, Any] | None = None
    result: dict[str, Any] | None = None
    attempts: int = 0
    max_attempts: int = 2
    created_at: float = field(default_factory=time.time)
    enqueued_at: float = field(default_factory=time.time)
    started_at: float | None = None
    finished_at: float | None = None
    lease_expires_at: float | None = None
    worker_id: str | None = None


class JobStore(Protocol):
    def create(self, job: JobRecord, payload: bytes) -> None: ...
    def get(self, job_id: str) -> JobRecord | None: ...
    def payload(self, job_id: str) -> bytes | None: ...
    def list_jobs(self, limit: int = 100, status: str | None = None) -> list[JobRecord]: ...
    def count_active(self) -> int: ...
    def claim(self, job_id: str, worker_id: str, lease_s: float) -> JobRecord | None: ...
    def heartbeat(
        self, job_id: str, worker_id: str, lease_s: float, progress: float | None = None
    ) -> bool: ...
    def finish(
        self, job_id: str, worker_id: str, status: str, result: Doc = None, error: Doc = None
    ) -> bool: ...
    def cancel(self, job_id: str) -> JobRecord | None: ...
    def expired(self, now: float) -> list[JobRecord]: ...
    def requeue_expired(self, job_id: str, attempts: int, now: float) -> bool: ...
    def fail_expired(
        self, job_id: str, attempts: int, now: float, error: dict[str, Any]
    ) -> bool: ...
    def stale_queued(self, older_than: float) -> list[JobRecord]: ...
    def touch_enqueued(self, job_id: str, now: float) -> bool: ...
    def purge_finished(self, before: float) -> int: ...
    def ping(self) -> bool: ...
    def close(self) -> None: ...


RECORD_FIELDS: tuple[str, ...] = tuple(
    "id kind params status progress error result attempts max_attempts created_at enqueued_at "
    "started_at finished_at lease_expires_at worker_id".split()
)
"""The fields of a ``JobRecord``, in the order the SQLite table stores them."""
