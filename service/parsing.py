"""Reading a mesh request: a multipart body (``mesh`` file + ``params`` JSON) or a JSON body with
the mesh in base64, into (mesh bytes, format, name, validated params)."""

from __future__ import annotations

import base64
import binascii
import json
from typing import Any, TypeVar

from fastapi import Request
from pydantic import BaseModel, ValidationError
from starlette.datastructures import UploadFile
from starlette.exceptions import HTTPException as StarletteHTTPException

from forcegrasp import api
from forcegrasp.service.errors import ApiError, describe_validation, validation_details

P = TypeVar("P", bound=BaseModel)

MAX_PARAMS_BYTES = 1 << 20
"""The largest ``params`` field of a multipart body, bytes."""


async def parse_mesh_request(
    request: Request, params_model: type[P], request_model: type[BaseModel]
) -> tuple[bytes, str, str | None, P]:
    """(mesh bytes, format, name, params) from a multipart or a JSON body."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype == "multipart/form-data":
        return await _parse_multipart(request, params_model)
    if ctype in ("application/json", "") or ctype.endswith("+json"):
        body = await request.body()
        try:
            doc = json.loads(body)
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ApiError(400, "bad_json", f"the body is not JSON: {e}") from e
        if not isinstance(doc, dict):
            raise ApiError(400, "bad_json", "the body must be a JSON object")
        req = validate(request_model, doc)
        mp: api.MeshPayload = req.mesh  # type: ignore[attr-defined]
        try:
            data = base64.b64decode(mp.data_base64, validate=True)
        except (binascii.Error, ValueError) as e:
            raise ApiError(400, "bad_base64", f"mesh.data_base64 is not base64: {e}") from e
        params = params_model.model_validate(req.model_dump(exclude={"mesh"}))
        return data, mp.format, mp.name, params
    raise ApiError(
        415,
        "unsupported_media_type",
        f"send multipart/form-data (mesh + params) or application/json, not {ctype!r}",
    )


async def _parse_multipart(
    request: Request, params_model: type[P]
) -> tuple[bytes, str, str | None, P]:
    try:
        form = await request.form(max_files=2, max_fields=8, max_part_size=MAX_PARAMS_BYTES)
    except StarletteHTTPException:
        raise
    except Exception as e:
        raise ApiError(400, "bad_multipart", f"the multipart body cannot be read: {e}") from e
    try:
        mesh = form.get("mesh")
        if not isinstance(mesh, UploadFile):
            raise ApiError(400, "mesh_missing", "the multipart body needs a file field 'mesh'")
        raw = form.get("params")
        if isinstance(raw, UploadFile):
            raw = (await raw.read(MAX_PARAMS_BYTES + 1)).decode("utf-8", "replace")
        fields: dict[str, Any] = {}
        if raw not in (None, ""):
            try:
                fields = json.loads(raw)  # type: ignore[arg-type]
            except (json.JSONDecodeError, UnicodeDecodeError) as e:
                raise ApiError(400, "bad_json", f"the 'params' field is not JSON: {e}") from e
            if not isinstance(fields, dict):
                raise ApiError(400, "bad_json", "the 'params' field must be a JSON object")
        fmt = fields.pop("format", None) or format_from_name(mesh.filename)
        name = fields.pop("name", None) or mesh.filename
        params = validate(params_model, fields)
        data = await mesh.read()
    finally:
        await form.close()
    return data, check_format(fmt), _name(name), params


def validate(model: type[P], doc: Any) -> P:
    """``model.model_validate(doc)``, a 422 ``invalid_params`` when it does not validate."""
    try:
        return model.model_validate(doc)
    except ValidationError as e:
        errs = e.errors(include_url=False)
        raise ApiError(
            422, "invalid_params", describe_validation(errs), validation_details(errs)
        ) from e


def format_from_name(filename: str | None) -> str | None:
    if not filename or "." not in filename:
        return None
    return filename.rsplit(".", 1)[1].lower()


def check_format(fmt: Any) -> str:
    """The lower-case mesh format, or a 400 ``unknown_format``."""
    if fmt is None:
        raise ApiError(
            400,
            "unknown_format",
            "cannot tell the mesh format: give the file a name ending in "
            + ", ".join("." + f for f in api.MESH_FORMATS)
            + " or a 'format' in params",
        )
    f = str(fmt).lower()
    if f not in api.MESH_FORMATS:
        raise ApiError(
            400,
            "unknown_format",
            f"format {str(fmt)[:20]!r} is not one of {', '.join(api.MESH_FORMATS)}",
        )
    return f


def _name(name: Any) -> str | None:
    return str(name)[:200] if name else None
