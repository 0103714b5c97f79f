"""The viewer's routes: ``GET /viewer`` (the page) and ``POST /viewer/object`` (the uploaded mesh as
the page draws it).

``/viewer`` is one self-contained HTML page (``page.build_page``): the user picks a mesh, n, gravity
and method; the page calls ``POST /viewer/object``, ``GET /v1/hand`` and ``POST /v1/grasps``
(``return_mesh`` and ``return_maps``) and draws the answer. ``POST /viewer/object`` takes the same
body as ``POST /v1/grasps`` (multipart ``mesh`` + ``params`` with ``units`` and ``gravity``) and
answers the loaded mesh in the mesh file's axes and origin, in metres (the frame of the grasps):
``{"name", "vertices": base64 little-endian float32 (M, 3), "shape", "faces": base64 int32
(G, 3), "faces_shape", "units": "m", "faces_total"}``. Neither is part of the versioned API (they
are left out of the OpenAPI document).
"""

from __future__ import annotations

import functools
from typing import Any

import anyio
from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, JSONResponse

from forcegrasp import api
from forcegrasp.service.parsing import parse_mesh_request

router = APIRouter()


@functools.cache
def _page() -> str:
    from forcegrasp.service.viewer.page import build_page

    return build_page(None)


@router.get("/viewer", response_class=HTMLResponse, include_in_schema=False)
async def viewer_page() -> HTMLResponse:
    return HTMLResponse(_page(), headers={"Cache-Control": "no-cache"})


def _object_answer(
    data: bytes, fmt: str, name: str | None, params: api.GenerateParams, max_faces: int
) -> dict[str, Any]:
    from forcegrasp.model.render.load import object_in_file_frame
    from forcegrasp.service import operations
    from forcegrasp.service.viewer.page import object_payload

    obj = operations.load_mesh(
        data, fmt, params.gravity, params.units, max_faces=max_faces, name=name
    )
    vertices, faces = object_in_file_frame(obj)
    return object_payload(vertices, faces, str(name or obj.name))


@router.post("/viewer/object", include_in_schema=False)
async def viewer_object(request: Request) -> JSONResponse:
    data, fmt, name, params = await parse_mesh_request(
        request, api.GenerateParams, api.GenerateRequest
    )
    max_faces = request.app.state.fg.settings.max_faces
    body = await anyio.to_thread.run_sync(_object_answer, data, fmt, name, params, max_faces)
    return JSONResponse(body)
