"""Job records: the service's own persistent state of every queued job, with leases.

huey delivers a task at most once (it takes the task off the queue before running it and has no
acknowledgement), so the guarantee "a job whose worker died is retried or failed, never lost or left
running" lives here: a worker *claims* a queued job (compare-and-set queued -> running), holds a
lease it renews from a heartbeat thread, and the reaper (``reap``) re-queues a running job whose
lease ran out (up to ``max_attempts`` runs) or fails it with the reason ``worker_lost``.

Every state change is a single compare-and-set, so a duplicate delivery, a late worker or a
cancelled job can never overwrite a newer state. Two stores behind one interface
(``base.JobStore``): SQLite (``sqlite_store``: a file under ``FORCEGRASP_DATA_DIR``, shared by
processes of one machine) and Redis (``redis_store``: shared by machines); the reaper in ``reaper``.
"""

from __future__ import annotations

from forcegrasp.service.jobs.base import (
    CANCELLED,
    FAILED,
    FINISHED,
    QUEUED,
    RECORD_FIELDS,
    RUNNING,
    SUCCEEDED,
    JobRecord,
    JobStore,
    new_job_id,
)
from forcegrasp.service.jobs.reaper import reap
from forcegrasp.service.jobs.redis_store import RedisJobStore
from forcegrasp.service.jobs.sqlite_store import SQLiteJobStore

__all__ = [
    "CANCELLED",
    "FAILED",
    "FINISHED",
    "QUEUED",
    "RECORD_FIELDS",
    "RUNNING",
    "SUCCEEDED",
    "JobRecord",
    "JobStore",
    "RedisJobStore",
    "SQLiteJobStore",
    "new_job_id",
    "reap",
]
