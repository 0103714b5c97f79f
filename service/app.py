"""The FastAPI application: ``create_app(settings)`` assembles the parts; ``uvicorn`` serves it
(``forcegrasp serve``).

Routes (``.routes``, which validate and delegate to ``.operations`` or the queue):

- ``GET /v1/health`` liveness; ``GET /v1/ready`` models loaded and queue reachable (503 if not).
- ``POST /v1/grasps`` (multipart ``mesh`` + ``params`` JSON, or JSON ``GenerateRequest``): grasps;
  with ``n`` above ``FORCEGRASP_SYNC_MAX_N`` the request is queued and answered 202.
- ``POST /v1/stability``: the scores of given hands. ``POST /v1/labels``: queued force labelling.
- ``GET /v1/hand``: the served hand's faces, parts and names (``.hand_routes``).
- ``GET /v1/jobs``, ``GET /v1/jobs/{id}``, ``DELETE /v1/jobs/{id}``.

The other parts: ``.state`` (what routes share), ``.parsing`` (mesh request bodies), ``.dispatch``
(run now or queue), ``.job_view`` (job records on the wire), ``.middleware`` (upload limit, API
keys), ``.error_handlers`` (every error is ``{"code", "message"}``, ``forcegrasp.api.ErrorResponse``)
and ``.openapi``.
"""

from __future__ import annotations

import logging
import threading
from contextlib import asynccontextmanager

from fastapi import FastAPI

from forcegrasp import __version__
from forcegrasp.service.error_handlers import install_error_handlers
from forcegrasp.service.middleware import ApiKeyMiddleware, BodyLimitMiddleware
from forcegrasp.service.openapi import install_openapi
from forcegrasp.service.routes import ROUTERS
from forcegrasp.service.settings import Settings
from forcegrasp.service.state import ServiceState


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
    install_error_handlers(app, settings.max_upload_bytes)
    for router in ROUTERS:
        app.include_router(router)
    install_openapi(app, with_keys=bool(settings.api_keys))
    # Added last = outermost: the key check runs before the body is read at all.
    app.add_middleware(BodyLimitMiddleware, limit=settings.max_upload_bytes)
    if settings.api_keys:
        app.add_middleware(ApiKeyMiddleware, keys=settings.api_keys)
    return app
