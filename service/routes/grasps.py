"""The mesh routes: ``POST /v1/grasps`` (answered now, or queued past ``FORCEGRASP_SYNC_MAX_N``),
``POST /v1/stability`` (scores of given hands) and ``POST /v1/labels`` (queued force labels)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from forcegrasp import api
from forcegrasp.service import operations
from forcegrasp.service.dispatch import queue_mesh_job, run_on_mesh
from forcegrasp.service.openapi import mesh_route
from forcegrasp.service.parsing import parse_mesh_request
from forcegrasp.service.state import service_state

router = APIRouter()


_ACCEPTED = {202: {"model": api.JobAccepted}}


@router.post(
    "/v1/grasps",
    response_model=api.GenerateResponse,
    **mesh_route(api.GenerateRequest, api.GenerateParams, "grasps", responses=_ACCEPTED),
)
async def grasps(request: Request) -> Any:
    state = service_state(request)
    data, fmt, name, params = await parse_mesh_request(
        request, api.GenerateParams, api.GenerateRequest
    )
    state.method_ready(params.method)
    if params.n > state.settings.sync_max_n:
        return await queue_mesh_job(state, "grasps", data, fmt, name, params)
    return await run_on_mesh(state, data, fmt, name, params, operations.generate)


@router.post(
    "/v1/stability",
    response_model=api.StabilityResponse,
    **mesh_route(api.StabilityRequest, api.StabilityParams, "grasps"),
)
async def stability(request: Request) -> Any:
    state = service_state(request)
    data, fmt, name, params = await parse_mesh_request(
        request, api.StabilityParams, api.StabilityRequest
    )
    state.capable("scores")
    return await run_on_mesh(state, data, fmt, name, params, operations.stability)


@router.post(
    "/v1/labels",
    status_code=202,
    response_model=api.JobAccepted,
    **mesh_route(api.LabelRequest, api.LabelParams, "jobs"),
)
async def labels(request: Request) -> Any:
    state = service_state(request)
    data, fmt, name, params = await parse_mesh_request(request, api.LabelParams, api.LabelRequest)
    state.capable("labels")
    return await queue_mesh_job(state, "labels", data, fmt, name, params)
