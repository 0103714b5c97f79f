"""The reaper: one pass re-queues or fails running jobs whose lease expired, re-enqueues queued jobs
whose task was lost, and purges old finished jobs."""

from __future__ import annotations

import time
from collections.abc import Callable

from forcegrasp.service.jobs.base import JobStore


def reap(
    store: JobStore,
    enqueue: Callable[[str], None],
    *,
    now: float | None = None,
    pending_ids: Callable[[], set[str]] | None = None,
    requeue_after_s: float = 60.0,
    ttl_s: float | None = None,
) -> dict[str, int]:
    """One pass of the reaper. Returns counts of what it did.

    - A running job whose lease expired (its worker died or hung) is re-queued if it has runs left
      (``attempts < max_attempts``), else failed with code ``worker_lost``.
    - A queued job not in the queue (``pending_ids``) for ``requeue_after_s`` is enqueued again:
      its task was taken by a worker that died before claiming it. Claims are compare-and-set,
      so a duplicate delivery is harmless.
    - Finished jobs older than ``ttl_s`` are deleted.
    """
    now = time.time() if now is None else now
    counts = {"requeued": 0, "failed": 0, "reenqueued": 0, "purged": 0}
    for job in store.expired(now):
        if job.attempts < job.max_attempts:
            if store.requeue_expired(job.id, job.attempts, now):
                enqueue(job.id)
                counts["requeued"] += 1
        else:
            err = {
                "code": "worker_lost",
                "message": f"the worker running this job stopped (run {job.attempts} of "
                f"{job.max_attempts}); its lease expired and no runs are left",
            }
            if store.fail_expired(job.id, job.attempts, now, err):
                counts["failed"] += 1
    if pending_ids is not None:
        stale = store.stale_queued(now - requeue_after_s)
        if stale:
            in_queue = pending_ids()
            for job in stale:
                if job.id not in in_queue and store.touch_enqueued(job.id, now):
                    enqueue(job.id)
                    counts["reenqueued"] += 1
    if ttl_s is not None:
        counts["purged"] = store.purge_finished(now - ttl_s)
    return counts
