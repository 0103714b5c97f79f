"""One JSON error shape (``{"code", "message"}``) for everything the app can raise: our
``ApiError``, request validation, Starlette's HTTP errors, a storage outage (503) and bugs (500)."""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from forcegrasp.service.errors import ApiError, describe_validation, validation_details
from forcegrasp.service.middleware import BodyTooLarge, too_large_body

log = logging.getLogger("forcegrasp.service")

STATUS_CODES = {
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
"""The ``code`` of a Starlette HTTP error by status."""


def error_response(e: ApiError) -> JSONResponse:
    return JSONResponse(e.body(), status_code=e.status, headers=e.headers)


def install_error_handlers(app: FastAPI, max_upload_bytes: int) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(request: Request, e: ApiError) -> JSONResponse:
        return error_response(e)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, e: RequestValidationError) -> JSONResponse:
        errs = list(e.errors())
        return error_response(
            ApiError(422, "invalid_params", describe_validation(errs), validation_details(errs))
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, e: StarletteHTTPException) -> JSONResponse:
        if isinstance(e, BodyTooLarge):
            return JSONResponse(too_large_body(max_upload_bytes), status_code=413)
        code = STATUS_CODES.get(e.status_code, f"http_{e.status_code}")
        return error_response(ApiError(e.status_code, code, str(e.detail), headers=e.headers))

    async def _storage_outage(request: Request, e: Exception) -> JSONResponse:
        log.error("queue storage unavailable on %s: %s", request.url.path, e)
        return error_response(
            ApiError(
                503,
                "queue_unavailable",
                f"the queue storage cannot be reached ({type(e).__name__}); retry later",
                headers={"Retry-After": "5"},
            )
        )

    # Registered by class (handled like an HTTP error) rather than in the catch-all below, which
    # Starlette re-raises after answering, dropping the client's connection.
    for exc_class in storage_outage_classes():
        app.add_exception_handler(exc_class, _storage_outage)

    @app.exception_handler(Exception)
    async def _internal(request: Request, e: Exception) -> JSONResponse:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return JSONResponse(
            {"code": "internal_error", "message": f"internal error ({type(e).__name__})"},
            status_code=500,
        )


def storage_outage_classes() -> list[type[Exception]]:
    """Redis down, or the SQLite file locked or unwritable: a 503, not a bug."""
    import sqlite3

    out: list[type[Exception]] = [sqlite3.OperationalError]
    try:
        import redis

        out += [redis.exceptions.ConnectionError, redis.exceptions.TimeoutError]
    except ImportError:
        pass
    return out
