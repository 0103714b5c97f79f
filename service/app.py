"""The FastAPI application: routes validate and delegate (``.operations``); jobs go to the queue.

``create_app(settings)`` builds the app; ``uvicorn`` serves it (``forcegrasp serve``). Routes:

- ``GET /v1/health`` liveness; ``GET /v1/ready`` models loaded and queue reachable (503 if not).
- ``POST /v1/grasps`` (multipart ``mesh`` + ``params`` JSON, or JSON ``GenerateRequest``): grasps;
  with ``n`` above ``FORCEGRASP_SYNC_MAX_N`` the request is queued and answered 202.
- ``POST /v1/stability``: the scores of given hands. ``POST /v1/labels``: queued force labelling.
- ``GET /v1/jobs``, ``GET /v1/jobs/{id}``, ``DELETE /v1/jobs/{id}``.

Every error is ``{"code", "message"}`` (``forcegrasp.api.ErrorResponse``).
"""

from __future__ import annotations

import base64
import binascii
import hmac
import json
import logging
import threading
from collections.abc import Callable
from contextlib import asynccontextmanager
from typing import Any, TypeVar

import anyio
from fastapi import FastAPI, Path, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ValidationError
from starlette.datastructures import UploadFile
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from forcegrasp import __version__, api
from forcegrasp.service import hand_routes, operations
from forcegrasp.service.errors import ApiError, describe_validation, validation_details
from forcegrasp.service.jobs import JobRecord, new_job_id
from forcegrasp.service.queue import Queue
from forcegrasp.service.settings import Settings

log = logging.getLogger("forcegrasp.service")
P = TypeVar("P", bound=BaseModel)

_STATUS_CODES = {
    400: "bad_request",
    401: "unauthorized",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    406: "not_acceptable",
    409: "conflict",
    413: "payload_too_large",
    415: "unsupported_media_type",
    422: "invalid_params",
    429: "too_many_requests",
    500: "internal_error",
    503: "not_ready",
}


def _error_response(e: ApiError) -> JSONResponse:
    return JSONResponse(e.body(), status_code=e.status, headers=e.headers)


# ------------------------------------------------------------------------------------ middleware


class BodyTooLarge(StarletteHTTPException):
    def __init__(self, limit: int) -> None:
        super().__init__(413, f"the request body is larger than the limit of {limit} bytes")


class BodyLimitMiddleware:
    """Refuse bodies over ``limit`` bytes: at once from ``Content-Length``, else while streaming
    (the counter raises inside ``receive``, so nothing past the limit is buffered)."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for k, v in scope.get("headers", ()):
            if k == b"content-length":
                try:
                    declared = int(v)
                except ValueError:
                    declared = -1
                if declared > self.limit:
                    await _send_json(send, 413, _too_large(self.limit))
                    return
        total = 0

        async def limited() -> Message:
            nonlocal total
            msg = await receive()
            if msg["type"] == "http.request":
                total += len(msg.get("body", b""))
                if total > self.limit:
                    raise BodyTooLarge(self.limit)
            return msg

        await self.app(scope, limited, send)


def _too_large(limit: int) -> dict[str, str]:
    return {
        "code": "payload_too_large",
        "message": f"the request body is larger than the upload limit of {limit / 2**20:g} MB"
        " (FORCEGRASP_MAX_UPLOAD_MB)",
    }


async def _send_json(send: Send, status: int, body: dict[str, Any]) -> None:
    data = json.dumps(body).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(data)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": data})


class ApiKeyMiddleware:
    """When keys are configured, every route but ``/v1/health`` needs ``Authorization: Bearer KEY``
    or ``X-API-Key: KEY``."""

    OPEN = frozenset({"/v1/health"})

    def __init__(self, app: ASGIApp, keys: tuple[str, ...]) -> None:
        self.app, self.keys = app, tuple(k.encode() for k in keys)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not self.keys or scope.get("path") in self.OPEN:
            await self.app(scope, receive, send)
            return
        given = None
        for k, v in scope.get("headers", ()):
            if k == b"x-api-key":
                given = v.strip()
            elif k == b"authorization" and v[:7].lower() == b"bearer ":
                given = v[7:].strip()
        if given is None:
            await _send_json(
                send, 401, {"code": "unauthorized", "message": "an API key is required"}
            )
            return
        if not any(hmac.compare_digest(given, k) for k in self.keys):
            await _send_json(
                send, 403, {"code": "forbidden", "message": "the API key is not valid"}
            )
            return
        await self.app(scope, receive, send)


# -------------------------------------------------------------------------------------- the state


class ServiceState:
    """What the routes share: settings, queue, the loaded methods, the sync-work limiter."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.queue = Queue(settings)
        self.methods: dict[str, str] = {m: "loading" for m in settings.methods if m != "all"}
        # What /v1/stability and /v1/labels need besides a method: name -> None or why not.
        self.capabilities: dict[str, str | None] = {"scores": "loading", "labels": "loading"}
        self.models_loaded = threading.Event()
        self.limiter = anyio.CapacityLimiter(settings.sync_concurrency)
        self.in_flight = 0
        self.hand: str | None = None
        self.reaper: Any = None

    def load_models(self) -> None:
        try:
            import torch

            from forcegrasp.model import pipeline

            torch.set_num_threads(self.settings.torch_threads)
            self.hand = pipeline.use_hand(self.settings.mano_path)
            self.methods = pipeline.load_methods(list(self.settings.methods))
            self.capabilities = pipeline.capabilities()
        except Exception as e:  # the import of the model itself failed
            log.exception("loading the models failed")
            why = f"unavailable: {type(e).__name__}: {e}"
            self.methods = {m: why for m in self.methods}
            self.capabilities = {k: why for k in self.capabilities}
        finally:
            self.models_loaded.set()
        log.info("methods: %s", self.methods)

    async def run_sync(self, fn: Callable[[], Any]) -> Any:
        """Run CPU work in a thread, at most ``sync_concurrency`` at once; 429 past the backlog."""
        s = self.settings
        if self.in_flight >= s.sync_concurrency + s.sync_backlog:
            raise ApiError(
                429,
                "busy",
                f"{self.in_flight} requests are being computed or waiting; retry later",
                headers={"Retry-After": "2"},
            )
        self.in_flight += 1
        try:
            return await anyio.to_thread.run_sync(fn, limiter=self.limiter)
        finally:
            self.in_flight -= 1

    def capable(self, name: str) -> None:
        if not self.models_loaded.is_set():
            raise ApiError(
                503, "not_ready", "the models are still loading", headers={"Retry-After": "5"}
            )
        why = self.capabilities.get(name)
        if why is not None:
            raise ApiError(503, "capability_unavailable", f"{name} are {why}")

    def method_ready(self, name: str) -> None:
        if not self.models_loaded.is_set():
            raise ApiError(
                503, "not_ready", "the models are still loading", headers={"Retry-After": "5"}
            )
        state = self.methods.get(name)
        if state is None:
            served = ", ".join(sorted(self.methods))
            raise ApiError(422, "unknown_method", f"no method {name[:64]!r} here; served: {served}")
        if state != "loaded":
            raise ApiError(503, "method_unavailable", f"method {name!r} is {state}")


# ---------------------------------------------------------------------------------- body parsing


_MAX_PARAMS_BYTES = 1 << 20


async def _parse_mesh_request(
    request: Request, params_model: type[P], request_model: type[BaseModel]
) -> tuple[bytes, str, str | None, P]:
    """(mesh bytes, format, name, params) from a multipart or a JSON body."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype == "multipart/form-data":
        try:
            form = await request.form(max_files=2, max_fields=8, max_part_size=_MAX_PARAMS_BYTES)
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
                raw = (await raw.read(_MAX_PARAMS_BYTES + 1)).decode("utf-8", "replace")
            fields: dict[str, Any] = {}
            if raw not in (None, ""):
                try:
                    fields = json.loads(raw)  # type: ignore[arg-type]
                except (json.JSONDecodeError, UnicodeDecodeError) as e:
                    raise ApiError(400, "bad_json", f"the 'params' field is not JSON: {e}") from e
                if not isinstance(fields, dict):
                    raise ApiError(400, "bad_json", "the 'params' field must be a JSON object")
            fmt = fields.pop("format", None) or _format_from_name(mesh.filename)
            name = fields.pop("name", None) or mesh.filename
            params = _validate(params_model, fields)
            data = await mesh.read()
        finally:
            await form.close()
        return data, _check_format(fmt), _name(name), params
    if ctype in ("application/json", "") or ctype.endswith("+json"):
        body = await request.body()
        try:
            doc = json.loads(body)
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ApiError(400, "bad_json", f"the body is not JSON: {e}") from e
        if not isinstance(doc, dict):
            raise ApiError(400, "bad_json", "the body must be a JSON object")
        req = _validate(request_model, doc)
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


def _validate(model: type[P], doc: Any) -> P:
    try:
        return model.model_validate(doc)
    except ValidationError as e:
        errs = e.errors(include_url=False)
        raise ApiError(
            422, "invalid_params", describe_validation(errs), validation_details(errs)
        ) from e


def _format_from_name(filename: str | None) -> str | None:
    if not filename or "." not in filename:
        return None
    return filename.rsplit(".", 1)[1].lower()


def _check_format(fmt: Any) -> str:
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


# ------------------------------------------------------------------------------------------ jobs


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


async def _submit(
    state: ServiceState, request: Request, kind: str, doc: dict[str, Any], data: bytes
) -> JSONResponse:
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


# -------------------------------------------------------------------------------------- the app


_ERR = {"model": api.ErrorResponse}
JOB_ID = Path(..., pattern=r"^[A-Za-z0-9_-]{1,64}$", description="a job id from a 202 answer")
_MESH_ERRORS: dict[int | str, dict[str, Any]] = {
    400: _ERR,
    413: _ERR,
    415: _ERR,
    422: _ERR,
    429: _ERR,
    503: _ERR,
}


def _mesh_body_schema(
    request_model: type[BaseModel], params_model: type[BaseModel]
) -> dict[str, Any]:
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


def create_app(settings: Settings | None = None, *, background: bool = True) -> FastAPI:
    """The service. ``background``: load the models and run the reaper in threads at start."""
    settings = settings or Settings.from_env()
    logging.basicConfig(level=settings.log_level.upper())

    @asynccontextmanager
    async def lifespan(app: FastAPI):  # type: ignore[no-untyped-def]
        state = ServiceState(settings)
        app.state.fg = state
        if background:
            threading.Thread(target=state.load_models, name="load-models", daemon=True).start()
            from forcegrasp.service.worker import Reaper

            state.reaper = Reaper(state.queue, settings)
            state.reaper.start()
        else:
            state.load_models()
        try:
            yield
        finally:
            if state.reaper is not None:
                state.reaper.stop.set()
            state.queue.close()

    app = FastAPI(
        title="forcegrasp",
        version=__version__,
        description="Force-aware stable grasp synthesis. Errors are always {code, message}.",
        lifespan=lifespan,
    )

    def st(request: Request) -> ServiceState:
        return request.app.state.fg  # type: ignore[no-any-return]

    # ---- error handlers: one JSON shape for everything
    @app.exception_handler(ApiError)
    async def _api_error(request: Request, e: ApiError) -> JSONResponse:
        return _error_response(e)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, e: RequestValidationError) -> JSONResponse:
        errs = list(e.errors())
        return _error_response(
            ApiError(422, "invalid_params", describe_validation(errs), validation_details(errs))
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, e: StarletteHTTPException) -> JSONResponse:
        if isinstance(e, BodyTooLarge):
            return JSONResponse(_too_large(settings.max_upload_bytes), status_code=413)
        code = _STATUS_CODES.get(e.status_code, f"http_{e.status_code}")
        return _error_response(ApiError(e.status_code, code, str(e.detail), headers=e.headers))

    async def _storage_outage(request: Request, e: Exception) -> JSONResponse:
        log.error("queue storage unavailable on %s: %s", request.url.path, e)
        return _error_response(
            ApiError(
                503,
                "queue_unavailable",
                f"the queue storage cannot be reached ({type(e).__name__}); retry later",
                headers={"Retry-After": "5"},
            )
        )

    # Registered by class (handled like an HTTP error) rather than in the catch-all below, which
    # Starlette re-raises after answering, dropping the client's connection.
    for exc_class in _storage_outage_classes():
        app.add_exception_handler(exc_class, _storage_outage)

    @app.exception_handler(Exception)
    async def _internal(request: Request, e: Exception) -> JSONResponse:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return JSONResponse(
            {"code": "internal_error", "message": f"internal error ({type(e).__name__})"},
            status_code=500,
        )

    # ---- health
    @app.get("/v1/health", response_model=api.Health, tags=["health"])
    async def health() -> api.Health:
        return api.Health(version=__version__)

    @app.get("/v1/ready", response_model=api.Readiness, responses={503: _ERR}, tags=["health"])
    async def ready(request: Request) -> Any:
        state = st(request)
        queue_ok = await anyio.to_thread.run_sync(state.queue.ping)
        loaded = state.models_loaded.is_set()
        methods_ok = loaded and all(v == "loaded" for v in state.methods.values())
        body = api.Readiness(
            ready=queue_ok and methods_ok,
            methods=dict(state.methods),
            queue=settings.backend,
            hand=state.hand,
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
            k
            for k, ok in body.checks.items()
            if not ok and k in ("queue", "models_loaded", "methods")
        ]
        return JSONResponse(
            {
                "code": "not_ready",
                "message": "not ready: " + ", ".join(why),
                "details": [
                    {"methods": body.methods, "checks": body.checks, "unavailable": body_caps}
                ],
            },
            status_code=503,
            headers={"Retry-After": "5"},
        )

    # ---- grasps
    @app.post(
        "/v1/grasps",
        response_model=api.GenerateResponse,
        responses={202: {"model": api.JobAccepted}, **_MESH_ERRORS},
        openapi_extra=_mesh_body_schema(api.GenerateRequest, api.GenerateParams),
        tags=["grasps"],
    )
    async def grasps(request: Request) -> Any:
        state = st(request)
        data, fmt, name, params = await _parse_mesh_request(
            request, api.GenerateParams, api.GenerateRequest
        )
        state.method_ready(params.method)
        if params.n > settings.sync_max_n:
            return await _queue_mesh_job(state, request, "grasps", data, fmt, name, params)
        return await _run_on_mesh(state, settings, data, fmt, name, params, operations.generate)

    @app.post(
        "/v1/stability",
        response_model=api.StabilityResponse,
        responses=_MESH_ERRORS,
        openapi_extra=_mesh_body_schema(api.StabilityRequest, api.StabilityParams),
        tags=["grasps"],
    )
    async def stability(request: Request) -> Any:
        state = st(request)
        data, fmt, name, params = await _parse_mesh_request(
            request, api.StabilityParams, api.StabilityRequest
        )
        state.capable("scores")
        return await _run_on_mesh(state, settings, data, fmt, name, params, operations.stability)

    @app.post(
        "/v1/labels",
        status_code=202,
        response_model=api.JobAccepted,
        responses=_MESH_ERRORS,
        openapi_extra=_mesh_body_schema(api.LabelRequest, api.LabelParams),
        tags=["jobs"],
    )
    async def labels(request: Request) -> Any:
        state = st(request)
        data, fmt, name, params = await _parse_mesh_request(
            request, api.LabelParams, api.LabelRequest
        )
        state.capable("labels")
        return await _queue_mesh_job(state, request, "labels", data, fmt, name, params)

    app.include_router(hand_routes.router)

    # ---- jobs
    @app.get(
        "/v1/jobs",
        response_model=api.JobList,
        responses={422: _ERR},
        tags=["jobs"],
        description="Newest first; without results (GET /v1/jobs/{job_id} has them).",
    )
    async def list_jobs(
        request: Request,
        status: api.JobStatus | None = None,
        limit: int = Query(50, ge=1, le=500),
    ) -> api.JobList:
        store = st(request).queue.store
        recs = await anyio.to_thread.run_sync(
            lambda: store.list_jobs(limit=limit, status=status.value if status else None)
        )
        # results only in GET /v1/jobs/{id}: a listing stays small
        return api.JobList(jobs=[job_to_api(j).model_copy(update={"result": None}) for j in recs])

    @app.get("/v1/jobs/{job_id}", response_model=api.Job, responses={404: _ERR}, tags=["jobs"])
    async def get_job(request: Request, job_id: str = JOB_ID) -> api.Job:
        store = st(request).queue.store
        j = await anyio.to_thread.run_sync(store.get, job_id)
        if j is None:
            raise ApiError(404, "job_not_found", f"no job {job_id[:64]!r}")
        return job_to_api(j)

    @app.delete(
        "/v1/jobs/{job_id}", response_model=api.Job, responses={404: _ERR, 409: _ERR}, tags=["jobs"]
    )
    async def cancel_job(request: Request, job_id: str = JOB_ID) -> api.Job:
        store = st(request).queue.store
        before = await anyio.to_thread.run_sync(store.get, job_id)
        if before is None:
            raise ApiError(404, "job_not_found", f"no job {job_id[:64]!r}")
        if before.status in ("succeeded", "failed", "cancelled"):
            raise ApiError(409, "job_finished", f"the job is already {before.status}")
        j = await anyio.to_thread.run_sync(store.cancel, job_id)
        assert j is not None
        return job_to_api(j)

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
        if settings.api_keys:
            comps_root = schema["components"]
            comps_root["securitySchemes"] = {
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

    # Added last = outermost: the key check runs before the body is read at all.
    app.add_middleware(BodyLimitMiddleware, limit=settings.max_upload_bytes)
    if settings.api_keys:
        app.add_middleware(ApiKeyMiddleware, keys=settings.api_keys)
    return app


def _storage_outage_classes() -> list[type[Exception]]:
    """Redis down, or the SQLite file locked or unwritable: a 503, not a bug."""
    import sqlite3

    out: list[type[Exception]] = [sqlite3.OperationalError]
    try:
        import redis

        out += [redis.exceptions.ConnectionError, redis.exceptions.TimeoutError]
    except ImportError:
        pass
    return out


def _load(settings: Settings, data: bytes, fmt: str, name: str | None, params: Any) -> Any:
    return operations.load_mesh(
        data, fmt, params.gravity, params.units, max_faces=settings.max_faces, name=name
    )


async def _validate_mesh(
    state: ServiceState, data: bytes, fmt: str, name: str | None, params: Any
) -> None:
    """Load the mesh once here so a bad one is a 4xx now rather than a failed job later."""
    await state.run_sync(lambda: _load(state.settings, data, fmt, name, params))


async def _queue_mesh_job(
    state: ServiceState,
    request: Request,
    kind: str,
    data: bytes,
    fmt: str,
    name: str | None,
    params: BaseModel,
) -> JSONResponse:
    """Check the mesh now (``_validate_mesh``), then queue a ``kind`` job on it: the 202 answer."""
    await _validate_mesh(state, data, fmt, name, params)
    doc = {"format": fmt, "name": name, "params": params.model_dump(mode="json")}
    return await _submit(state, request, kind, doc, data)


async def _run_on_mesh(
    state: ServiceState,
    settings: Settings,
    data: bytes,
    fmt: str,
    name: str | None,
    params: Any,
    operation: Callable[[Any, Any], Any],
) -> Any:
    """Load the mesh and answer ``operation(obj, params)`` now, in the worker threads."""

    def work() -> Any:
        obj = _load(settings, data, fmt, name, params)
        return operation(obj, params)

    return await state.run_sync(work)
