"""The OpenAPI document: the mesh routes' two body shapes (JSON or multipart), the error responses
of each route, and the security schemes when API keys are configured."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel

from forcegrasp import api

ERR = {"model": api.ErrorResponse}
MESH_ERRORS: dict[int | str, dict[str, Any]] = {
    400: ERR,
    413: ERR,
    415: ERR,
    422: ERR,
    429: ERR,
    503: ERR,
}


def mesh_body_schema(
    request_model: type[BaseModel], params_model: type[BaseModel]
) -> dict[str, Any]:
    """``openapi_extra`` of a mesh route: a JSON ``request_model`` or multipart mesh + params."""
    return {
        "requestBody": {
            "required": True,
            "content": {
                "application/json": {
                    "schema": {"$ref": f"#/components/schemas/{request_model.__name__}"}
                },
                "multipart/form-data": {
                    "schema": {
                        "type": "object",
                        "required": ["mesh"],
                        "properties": {
                            "mesh": {"type": "string", "format": "binary"},
                            "params": {
                                "type": "string",
                                "description": f"JSON object: {params_model.__name__}, plus an "
                                "optional 'format' and 'name'",
                            },
                        },
                    }
                },
            },
        }
    }


def mesh_route(
    request_model: type[BaseModel], params_model: type[BaseModel], tag: str, **extra: Any
) -> dict[str, Any]:
    """The route options of a mesh route: its errors, its two body shapes and its tag."""
    responses = {**extra.pop("responses", {}), **MESH_ERRORS}
    body = mesh_body_schema(request_model, params_model)
    return {"responses": responses, "openapi_extra": body, "tags": [tag], **extra}


def install_openapi(app: FastAPI, with_keys: bool) -> None:
    """Replace ``app.openapi`` by one that adds the JSON request models the mesh routes read
    themselves, and (``with_keys``) the bearer / X-API-Key schemes on every route but health."""

    def custom_openapi() -> dict[str, Any]:
        if app.openapi_schema:
            return app.openapi_schema
        schema = get_openapi(
            title=app.title, version=app.version, description=app.description, routes=app.routes
        )
        comps = schema.setdefault("components", {}).setdefault("schemas", {})
        for m in (api.GenerateRequest, api.StabilityRequest, api.LabelRequest):
            js = m.model_json_schema(ref_template="#/components/schemas/{model}")
            for k, v in js.pop("$defs", {}).items():
                comps.setdefault(k, v)
            comps[m.__name__] = js
        if with_keys:
            schema["components"]["securitySchemes"] = {
                "bearer": {"type": "http", "scheme": "bearer"},
                "apiKey": {"type": "apiKey", "in": "header", "name": "X-API-Key"},
            }
            for path, ops in schema["paths"].items():
                if path != "/v1/health":
                    for op in ops.values():
                        op["security"] = [{"bearer": []}, {"apiKey": []}]
        app.openapi_schema = schema
        return schema

    app.openapi = custom_openapi  # type: ignore[method-assign]
