"""``GET /v1/hand``: the served hand's faces, vertex parts and names, once per client.

``Grasp.mesh`` (``params.return_mesh``) carries only each grasp's vertices; the topology here is the
same for every grasp of the served hand model, so a viewer fetches it once. The answer has a strong
``ETag``; a request with a matching ``If-None-Match`` is answered 304 with no body.
"""

from __future__ import annotations

import hashlib
from typing import Any

import anyio
from fastapi import APIRouter, Request, Response

from forcegrasp import api
from forcegrasp.service import operations
from forcegrasp.service.errors import ApiError

router = APIRouter()
_ERR: dict[int | str, dict[str, Any]] = {503: {"model": api.ErrorResponse}}


def _etag(body: api.HandModel) -> str:
    return '"' + hashlib.sha256(body.model_dump_json().encode()).hexdigest()[:32] + '"'


@router.get(
    "/v1/hand",
    response_model=api.HandModel,
    responses={304: {"description": "not modified (If-None-Match)"}, **_ERR},
    tags=["hand"],
    description="The served hand model: faces (F, 3), the part of each vertex, part and joint names.",
)
async def hand(request: Request, response: Response) -> Any:
    state = request.app.state.fg
    if not state.models_loaded.is_set():
        raise ApiError(
            503, "not_ready", "the models are still loading", headers={"Retry-After": "5"}
        )
    body = await anyio.to_thread.run_sync(operations.hand_model)
    tag = _etag(body)
    if tag in [t.strip() for t in request.headers.get("if-none-match", "").split(",")]:
        return Response(status_code=304, headers={"ETag": tag})
    response.headers["ETag"] = tag
    response.headers["Cache-Control"] = "no-cache"
    return body
