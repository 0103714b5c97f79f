"""Queue workers: a huey consumer whose task claims a job record, holds its lease with a heartbeat,
runs the job, and stores the result or the reason it failed.

One worker process runs one job at a time (a thread-type huey worker), so the process is the unit
that can die: ``forcegrasp serve`` restarts dead worker processes, and the reaper (also run here)
re-queues or fails a job whose lease ran out.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import traceback
import uuid
from typing import Any

from forcegrasp import api
from forcegrasp.service import operations
from forcegrasp.service.errors import ApiError
from forcegrasp.service.jobs import CANCELLED, FAILED, RUNNING, SUCCEEDED, reap
from forcegrasp.service.memory import collect_request_garbage, freeze_startup_heap
from forcegrasp.service.queue import Queue
from forcegrasp.service.settings import Settings

log = logging.getLogger("forcegrasp.worker")

# How often a running job's progress is written (and its cancel looked for), in seconds.
PROGRESS_WRITE_S = 0.5

_RUNTIME: WorkerRuntime | None = None


class JobAborted(Exception):
    """The job was cancelled or its lease was taken away while it ran."""


class WorkerRuntime:
    """Per-process state of a worker: settings, queue, identity, loaded methods."""

    def __init__(self, settings: Settings, queue: Queue | None = None) -> None:
        self.settings = settings
        self.queue = queue or Queue(settings)
        self.worker_id = f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:6]}"
        self.methods: dict[str, str] = {}

    def load_models(self) -> None:
        from forcegrasp.model import pipeline

        _configure_torch(self.settings.torch_threads)
        pipeline.use_hand(self.settings.mano_path)
        self.methods = pipeline.load_methods(list(self.settings.methods))
        for name, state in self.methods.items():
            log.info("method %s: %s", name, state)
        freeze_startup_heap()  # see service.memory


def install_runtime(rt: WorkerRuntime) -> None:
    global _RUNTIME
    _RUNTIME = rt


def _configure_torch(threads: int) -> None:
    import torch

    torch.set_num_threads(threads)


class _Heartbeat(threading.Thread):
    """Renews the lease every third of it and writes progress; flags loss of the job."""

    def __init__(self, rt: WorkerRuntime, job_id: str) -> None:
        super().__init__(daemon=True, name=f"heartbeat-{job_id[:8]}")
        self.rt, self.job_id = rt, job_id
        self.progress: float | None = None
        self.lost = threading.Event()
        self.stop = threading.Event()

    def beat(self) -> None:
        ok = self.rt.queue.store.heartbeat(
            self.job_id, self.rt.worker_id, self.rt.settings.job_lease_s, self.progress
        )
        if not ok:
            self.lost.set()

    def run(self) -> None:
        period = max(0.2, self.rt.settings.job_lease_s / 3.0)
        while not self.stop.wait(period):
            try:
                self.beat()
            except Exception:  # a store hiccup: try again next period
                log.exception("heartbeat of job %s failed", self.job_id)
            if self.lost.is_set():
                return


def execute_job(job_id: str) -> None:
    """The huey task body: run job ``job_id`` if it can still be claimed."""
    rt = _RUNTIME
    if rt is None:
        rt = WorkerRuntime(Settings.from_env())
        rt.load_models()
        install_runtime(rt)
    store = rt.queue.store
    job = store.claim(job_id, rt.worker_id, rt.settings.job_lease_s)
    if job is None:
        log.info("job %s not claimable (cancelled, done or taken); skipped", job_id)
        return
    log.info("job %s (%s) run %d/%d started", job_id, job.kind, job.attempts, job.max_attempts)
    hb = _Heartbeat(rt, job_id)
    hb.start()

    last_beat = [time.monotonic()]

    def progress(f: float) -> None:
        """Called by the pipeline as the work goes (per optimisation step for physics): records
        the share done and, at most every ``PROGRESS_WRITE_S``, writes it and renews the lease
        from this thread, so that a cancel is seen within that period, not the heartbeat's."""
        hb.progress = min(1.0, max(0.0, float(f)))
        if hb.lost.is_set():
            raise JobAborted("the job was cancelled or its lease expired")
        now = time.monotonic()
        if now - last_beat[0] < PROGRESS_WRITE_S:
            return
        last_beat[0] = now
        try:
            hb.beat()
        except Exception:  # a store hiccup: the heartbeat thread tries again
            log.warning("progress write of job %s failed", job_id, exc_info=True)
        if hb.lost.is_set():
            raise JobAborted("the job was cancelled or its lease expired")

    status, result, error = FAILED, None, None
    try:
        payload = store.payload(job_id)
        if payload is None:
            raise ApiError(500, "payload_missing", "the job's input is gone")
        result = run_job(job.kind, job.params, payload, rt.settings, progress)
        status = SUCCEEDED
    except JobAborted as e:
        status, error = CANCELLED, {"code": "aborted", "message": str(e)}
    except ApiError as e:
        error = e.body()
    except Exception as e:
        log.error("job %s failed:\n%s", job_id, traceback.format_exc())
        error = {"code": "internal_error", "message": f"{type(e).__name__}: {e}"}
    finally:
        hb.stop.set()
        collect_request_garbage()
    if status == CANCELLED:
        return  # the record already says cancelled (or was re-queued by the reaper)
    if not store.finish(job_id, rt.worker_id, status, result=result, error=error):
        current = store.get(job_id)
        log.warning(
            "job %s finished here but its record is now %s; result dropped",
            job_id,
            current.status if current else "gone",
        )
    else:
        log.info("job %s %s", job_id, status)


def run_job(
    kind: str, params: dict[str, Any], payload: bytes, settings: Settings, progress: Any
) -> dict[str, Any]:
    """Run one job of ``kind`` on its stored params and mesh bytes; returns the result JSON."""
    if kind == "dataset-unit":  # a training-data build unit, no mesh (service.dataset_queue)
        from forcegrasp.service.dataset_queue import run_dataset_unit

        return run_dataset_unit(params, progress)
    fmt, name = params["format"], params.get("name")
    handlers: dict[str, tuple[Any, Any]] = {
        "labels": (api.LabelParams, operations.labels),
        "grasps": (api.GenerateParams, operations.generate),
    }
    if kind not in handlers:
        raise ApiError(500, "unknown_job_kind", f"no handler for job kind {kind!r}")
    params_model, operation = handlers[kind]
    jp = params_model.model_validate(params["params"])
    obj = operations.load_mesh(
        payload, fmt, jp.gravity, jp.units, max_faces=settings.max_faces, name=name
    )
    progress(0.0)
    return operation(obj, jp, progress=progress).model_dump(mode="json")


class Reaper(threading.Thread):
    """Background reaper loop (see ``jobs.reap``)."""

    def __init__(self, queue: Queue, settings: Settings) -> None:
        super().__init__(daemon=True, name="reaper")
        self.queue, self.settings = queue, settings
        self.stop = threading.Event()

    def run_once(self) -> dict[str, int]:
        counts = reap(
            self.queue.store,
            self.queue.enqueue,
            pending_ids=self.queue.pending_ids,
            requeue_after_s=max(30.0, 2 * self.settings.job_lease_s),
            ttl_s=self.settings.job_ttl_s,
        )
        if any(counts.values()):
            log.info("reaper: %s", counts)
        return counts

    def run(self) -> None:
        while not self.stop.wait(self.settings.reaper_interval_s):
            try:
                self.run_once()
            except Exception as e:  # storage down: say so once per pass, try again next time
                log.warning("reaper pass failed: %s: %s", type(e).__name__, e)


def run_worker(settings: Settings) -> int:
    """Run one worker process until SIGINT/SIGTERM: load the models, reap, consume."""
    from huey.consumer import Consumer

    rt = WorkerRuntime(settings)
    rt.load_models()
    install_runtime(rt)
    reaper = Reaper(rt.queue, settings)
    reaper.start()
    log.info("worker %s on %s queue %r", rt.worker_id, settings.backend, settings.queue_name)
    consumer: Consumer = rt.queue.huey.create_consumer(
        workers=1,
        worker_type="thread",
        periodic=False,
        initial_delay=0.05,
        max_delay=0.5,
        backoff=1.15,
        check_worker_health=True,
    )
    consumer.run()
    reaper.stop.set()
    return 0


__all__ = ["RUNNING", "WorkerRuntime", "execute_job", "run_job", "run_worker", "Reaper"]
