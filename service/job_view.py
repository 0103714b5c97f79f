"""Jobs at the edge of the service: a stored ``JobRecord`` as the wire ``api.Job``, and submitting a
new job (the queue-size check, the record, the enqueue, the 202 answer)."""

from __future__ import annotations

from typing import Any

import anyio
from fastapi.responses import JSONResponse

from forcegrasp import api
from forcegrasp.service.errors import ApiError
from forcegrasp.service.jobs import JobRecord, new_job_id
from forcegrasp.service.state import ServiceState


def job_to_api(j: JobRecord) -> api.Job:
    return api.Job(
        id=j.id,
        kind=j.kind,  # type: ignore[arg-type]
        status=api.JobStatus(j.status),
        progress=min(1.0, max(0.0, j.progress)),
        error=api.ErrorResponse(**j.error) if j.error else None,
        result=j.result,
        attempts=j.attempts,
        created_at=j.created_at,
        started_at=j.started_at,
        finished_at=j.finished_at,
    )


async def submit_job(
    state: ServiceState, kind: str, doc: dict[str, Any], data: bytes
) -> JSONResponse:
    """Store and enqueue a ``kind`` job with parameters ``doc`` and payload ``data``: the 202
    answer, or a 429 ``queue_full`` past ``FORCEGRASP_QUEUE_MAX`` active jobs."""
    s = state.settings
    active = await anyio.to_thread.run_sync(state.queue.store.count_active)
    if active >= s.queue_max:
        raise ApiError(
            429,
            "queue_full",
            f"{active} jobs are queued or running (FORCEGRASP_QUEUE_MAX={s.queue_max}); retry later",
            headers={"Retry-After": "10"},
        )
    job = JobRecord(id=new_job_id(), kind=kind, params=doc, max_attempts=s.job_max_attempts)

    def store_and_enqueue() -> None:
        state.queue.store.create(job, data)
        state.queue.enqueue(job.id)

    await anyio.to_thread.run_sync(store_and_enqueue)
    url = f"/v1/jobs/{job.id}"
    body = api.JobAccepted(job_id=job.id, url=url)
    return JSONResponse(body.model_dump(mode="json"), status_code=202, headers={"Location": url})
