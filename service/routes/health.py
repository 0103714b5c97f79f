"""``GET /v1/health`` (liveness) and ``GET /v1/ready`` (models loaded and queue reachable)."""

from __future__ import annotations

from typing import Any

import anyio
from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from forcegrasp import __version__, api
from forcegrasp.service.openapi import ERR
from forcegrasp.service.state import service_state

router = APIRouter(tags=["health"])


@router.get("/v1/health", response_model=api.Health)
async def health() -> api.Health:
    return api.Health(version=__version__)


@router.get("/v1/ready", response_model=api.Readiness, responses={503: ERR})
async def ready(request: Request) -> Any:
    state = service_state(request)
    queue_ok = await anyio.to_thread.run_sync(state.queue.ping)
    loaded = state.models_loaded.is_set()
    methods_ok = loaded and all(v == "loaded" for v in state.methods.values())
    body = api.Readiness(
        ready=queue_ok and methods_ok,
        methods=dict(state.methods),
        queue=state.settings.backend,
        hand=state.hand,
        default_method=api.DEFAULT_METHOD,
        checks={
            "queue": queue_ok,
            "models_loaded": loaded,
            "methods": methods_ok,
            **{k: v is None for k, v in state.capabilities.items()},
        },
    )
    if body.ready:
        return body
    body_caps = {k: v for k, v in state.capabilities.items() if v is not None}
    why = [
        k for k, ok in body.checks.items() if not ok and k in ("queue", "models_loaded", "methods")
    ]
    return JSONResponse(
        {
            "code": "not_ready",
            "message": "not ready: " + ", ".join(why),
            "details": [{"methods": body.methods, "checks": body.checks, "unavailable": body_caps}],
        },
        status_code=503,
        headers={"Retry-After": "5"},
    )
