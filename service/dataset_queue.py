"""Training-data build units as jobs of the service queue: the same huey queue, job records, leases,
retries and ``forcegrasp worker`` processes that run the labelling jobs. No second scheduler.

The driver (``forcegrasp dataset --queue``) creates one job of kind ``dataset-unit`` per unit
(params ``{"unit": UnitSpec.to_dict()}``, no mesh payload: the worker makes the training object
from its name), waits for them and hands each result to the data set folder as it comes. It keeps
``<folder>/queue-jobs.jsonl`` (unit id -> job id), so a driver restarted while jobs are queued or
running waits for those jobs instead of queueing the units again. A worker that dies mid-unit is
handled by the reaper like any job (re-queued, then failed with ``worker_lost``); a failed unit is
reported and queued again by the next run of the driver.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from forcegrasp.service.errors import ApiError
from forcegrasp.service.jobs import CANCELLED, FAILED, SUCCEEDED, JobRecord, new_job_id
from forcegrasp.service.queue import Queue
from forcegrasp.service.settings import Settings

DATASET_KIND = "dataset-unit"
INDEX = "queue-jobs.jsonl"


def run_dataset_unit(params: dict[str, Any], progress: Callable[[float], None]) -> dict[str, Any]:
    """The worker's side: build the unit in ``params["unit"]``; its records as JSON."""
    from forcegrasp.model.data.units import build_unit_json

    spec = params.get("unit")
    if not isinstance(spec, dict):
        raise ApiError(422, "invalid_unit", "a dataset-unit job needs params {'unit': {...}}")
    try:
        from forcegrasp.model.data.units import UnitSpec

        UnitSpec.from_dict(spec)
    except (ValueError, TypeError) as exc:
        raise ApiError(422, "invalid_unit", str(exc)) from exc
    t0 = time.process_time()
    out = build_unit_json(spec, progress=progress)
    out["cpu_s"] = round(time.process_time() - t0, 3)
    return out


def _read_index(path: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    if not path.exists():
        return out
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            d = json.loads(line)
            out[str(d["unit"])] = str(d["job"])
        except (ValueError, KeyError, TypeError):
            continue
    return out


def submit_unit(queue: Queue, spec: dict[str, Any], settings: Settings) -> str:
    """Create and enqueue one ``dataset-unit`` job; returns its id."""
    job = JobRecord(
        id=new_job_id(),
        kind=DATASET_KIND,
        params={"unit": spec},
        max_attempts=settings.job_max_attempts,
    )
    queue.store.create(job, b"{}")
    queue.enqueue(job.id)
    return job.id


def queue_results(
    specs: list[dict[str, Any]],
    folder: str | Path,
    settings: Settings,
    log: Callable[[str], None] | None = None,
    poll_s: float = 2.0,
    timeout_s: float | None = None,
) -> Iterator[dict[str, Any]]:
    """Queue the units of ``specs`` (or find their jobs from an earlier run) and yield each unit's
    result as its job ends, in the form ``engine.run_units`` stages."""
    from forcegrasp.model.data.units import UnitSpec

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    index_path = folder / INDEX
    known = _read_index(index_path)
    queue = Queue(settings)
    waiting: dict[str, str] = {}  # job id -> unit id
    reused = 0
    try:
        with open(index_path, "a", encoding="utf-8") as index:
            for spec in specs:
                uid = UnitSpec.from_dict(spec).id
                jid = known.get(uid)
                rec = queue.store.get(jid) if jid else None
                if rec is not None and rec.status not in (FAILED, CANCELLED):
                    reused += 1
                else:
                    jid = submit_unit(queue, spec, settings)
                    index.write(json.dumps({"unit": uid, "job": jid}) + "\n")
                    index.flush()
                waiting[str(jid)] = uid
        if log:
            log(f"queue: {len(waiting) - reused} units queued, {reused} already queued or running")
        t0 = time.time()
        while waiting:
            for jid in list(waiting):
                rec = queue.store.get(jid)
                uid = waiting[jid]
                if rec is None:
                    del waiting[jid]
                    yield {"id": uid, "ok": False, "error": f"job {jid} is gone from the store"}
                elif rec.status == SUCCEEDED:
                    del waiting[jid]
                    yield {"id": uid, "ok": True, "job": jid, **(rec.result or {})}
                elif rec.status in (FAILED, CANCELLED):
                    del waiting[jid]
                    err = rec.error or {}
                    yield {
                        "id": uid,
                        "ok": False,
                        "job": jid,
                        "error": f"{err.get('code', rec.status)}: {err.get('message', '')}",
                    }
            if waiting:
                if timeout_s is not None and time.time() - t0 > timeout_s:
                    raise TimeoutError(f"{len(waiting)} dataset units still waiting on the queue")
                time.sleep(poll_s)
    finally:
        queue.close()


__all__ = ["DATASET_KIND", "queue_results", "run_dataset_unit", "submit_unit"]
