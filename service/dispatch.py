"""Work on an uploaded mesh: answered now in the worker threads (``run_on_mesh``), or checked now
and queued as a job (``queue_mesh_job``). The physics lives in ``.operations``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi.responses import JSONResponse
from pydantic import BaseModel

from forcegrasp.service import operations
from forcegrasp.service.job_view import submit_job
from forcegrasp.service.settings import Settings
from forcegrasp.service.state import ServiceState


def _load(settings: Settings, data: bytes, fmt: str, name: str | None, params: Any) -> Any:
    return operations.load_mesh(
        data, fmt, params.gravity, params.units, max_faces=settings.max_faces, name=name
    )


async def queue_mesh_job(
    state: ServiceState,
    kind: str,
    data: bytes,
    fmt: str,
    name: str | None,
    params: BaseModel,
) -> JSONResponse:
    """Load the mesh once now, so that a bad one is a 4xx now rather than a failed job later, then
    queue a ``kind`` job on it: the 202 answer."""
    await state.run_sync(lambda: _load(state.settings, data, fmt, name, params))
    doc = {"format": fmt, "name": name, "params": params.model_dump(mode="json")}
    return await submit_job(state, kind, doc, data)


async def run_on_mesh(
    state: ServiceState,
    data: bytes,
    fmt: str,
    name: str | None,
    params: Any,
    operation: Callable[[Any, Any], Any],
) -> Any:
    """Load the mesh and answer ``operation(obj, params)`` now, in the worker threads."""

    def work() -> Any:
        obj = _load(state.settings, data, fmt, name, params)
        return operation(obj, params)

    return await state.run_sync(work)
