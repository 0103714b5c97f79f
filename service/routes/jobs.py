"""``GET /v1/jobs``, ``GET /v1/jobs/{job_id}`` and ``DELETE /v1/jobs/{job_id}`` (cancel)."""

from __future__ import annotations

import anyio
from fastapi import APIRouter, Path, Query, Request

from forcegrasp import api
from forcegrasp.service.errors import ApiError
from forcegrasp.service.job_view import job_to_api
from forcegrasp.service.openapi import ERR
from forcegrasp.service.state import service_state

router = APIRouter(tags=["jobs"])

JOB_ID = Path(..., pattern=r"^[A-Za-z0-9_-]{1,64}$", description="a job id from a 202 answer")


def finished_message(status: str) -> str:
    """Why a finished job cannot be cancelled, in plain words."""
    done = {"succeeded": "has already succeeded", "failed": "has already failed",
            "cancelled": "was already cancelled"}  # fmt: skip
    return (
        f"the job {done.get(status, 'has already ended')}: only a queued or running job can be "
        "cancelled"
    )


@router.get(
    "/v1/jobs",
    response_model=api.JobList,
    responses={422: ERR},
    description="Newest first; without results (GET /v1/jobs/{job_id} has them).",
)
async def list_jobs(
    request: Request,
    status: api.JobStatus | None = None,
    limit: int = Query(50, ge=1, le=500),
) -> api.JobList:
    store = service_state(request).queue.store
    recs = await anyio.to_thread.run_sync(
        lambda: store.list_jobs(limit=limit, status=status.value if status else None)
    )
    # results only in GET /v1/jobs/{id}: a listing stays small
    return api.JobList(jobs=[job_to_api(j).model_copy(update={"result": None}) for j in recs])


@router.get("/v1/jobs/{job_id}", response_model=api.Job, responses={404: ERR})
async def get_job(request: Request, job_id: str = JOB_ID) -> api.Job:
    store = service_state(request).queue.store
    j = await anyio.to_thread.run_sync(store.get, job_id)
    if j is None:
        raise ApiError(404, "job_not_found", f"no job {job_id[:64]!r}")
    return job_to_api(j)


@router.delete("/v1/jobs/{job_id}", response_model=api.Job, responses={404: ERR, 409: ERR})
async def cancel_job(request: Request, job_id: str = JOB_ID) -> api.Job:
    store = service_state(request).queue.store
    before = await anyio.to_thread.run_sync(store.get, job_id)
    if before is None:
        raise ApiError(404, "job_not_found", f"no job {job_id[:64]!r}")
    if before.status in ("succeeded", "failed", "cancelled"):
        raise ApiError(409, "job_finished", finished_message(before.status))
    j = await anyio.to_thread.run_sync(store.cancel, job_id)
    assert j is not None
    return job_to_api(j)
