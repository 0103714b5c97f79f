"""What the routes share (``request.app.state.fg``): settings, the queue, the loaded methods and
capabilities, and the limiter of synchronous CPU work."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

import anyio
from starlette.requests import Request

from forcegrasp.service.errors import ApiError
from forcegrasp.service.memory import collect_request_garbage, freeze_startup_heap
from forcegrasp.service.queue import Queue
from forcegrasp.service.settings import Settings

log = logging.getLogger("forcegrasp.service")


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
            freeze_startup_heap()  # see service.memory: keeps full collections cheap
            self.models_loaded.set()
        log.info("methods: %s", self.methods)

    async def run_sync(self, fn: Callable[[], Any]) -> Any:
        """Run CPU work in a thread, at most ``sync_concurrency`` at once; 429 past the backlog.

        The request's garbage (meshes in reference cycles, see ``service.memory``) is collected
        in the same thread before it is given back."""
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
            return await anyio.to_thread.run_sync(_collected(fn), limiter=self.limiter)
        finally:
            self.in_flight -= 1

    def _loaded(self) -> None:
        if not self.models_loaded.is_set():
            raise ApiError(
                503, "not_ready", "the models are still loading", headers={"Retry-After": "5"}
            )

    def capable(self, name: str) -> None:
        self._loaded()
        why = self.capabilities.get(name)
        if why is not None:
            raise ApiError(503, "capability_unavailable", f"{name} are {why}")

    def method_ready(self, name: str) -> None:
        self._loaded()
        state = self.methods.get(name)
        if state is None:
            served = ", ".join(sorted(self.methods))
            raise ApiError(422, "unknown_method", f"no method {name[:64]!r} here; served: {served}")
        if state != "loaded":
            raise ApiError(503, "method_unavailable", f"method {name!r} is {state}")


def _collected(fn: Callable[[], Any]) -> Callable[[], Any]:
    def run() -> Any:
        try:
            return fn()
        finally:
            collect_request_garbage()

    return run


def service_state(request: Request) -> ServiceState:
    """The ``ServiceState`` of the app serving ``request``."""
    return request.app.state.fg  # type: ignore[no-any-return]
