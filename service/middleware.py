"""ASGI middleware of the service: the upload limit and the API-key check.

Both answer their refusals themselves in the service's one error shape (``{"code", "message"}``),
before FastAPI sees the request."""

from __future__ import annotations

import hmac
import json
from typing import Any

from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send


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
                    await send_json(send, 413, too_large_body(self.limit))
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


def too_large_body(limit: int) -> dict[str, str]:
    """The 413 error body for an upload limit of ``limit`` bytes."""
    return {
        "code": "payload_too_large",
        "message": f"the request body is larger than the upload limit of {limit / 2**20:g} MB"
        " (FORCEGRASP_MAX_UPLOAD_MB)",
    }


async def send_json(send: Send, status: int, body: dict[str, Any]) -> None:
    """Answer ``body`` as JSON with ``status`` directly on the ASGI ``send`` (closes the
    connection: the request body may be left unread)."""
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
    """When keys are configured, every route but ``/v1/health`` and the viewer's page (``/viewer``:
    no data; the page sends the key the user types) needs ``Authorization: Bearer KEY`` or
    ``X-API-Key: KEY``."""

    OPEN = frozenset({"/v1/health", "/viewer"})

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
            await send_json(
                send, 401, {"code": "unauthorized", "message": "an API key is required"}
            )
            return
        if not any(hmac.compare_digest(given, k) for k in self.keys):
            await send_json(send, 403, {"code": "forbidden", "message": "the API key is not valid"})
            return
        await self.app(scope, receive, send)
