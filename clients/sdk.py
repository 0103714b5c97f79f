"""``Client`` / ``AsyncClient`` and their ``Job`` handles. Imports only httpx, pydantic and
``forcegrasp.api``.

Meshes: ``generate(..., return_mesh=True)`` answers grasps whose ``hand_mesh()`` and
``save_ply(path, object=mesh)`` work at once: the client fetches ``GET /v1/hand`` (faces and parts)
once, caches it (``Client.hand()``) and hands it to the grasps. No numpy or torch is involved.
"""

from __future__ import annotations

import asyncio
import json
import os
import random
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
from pydantic import BaseModel

from forcegrasp import api
from forcegrasp.client.errors import (
    ConnectionFailed,
    JobFailed,
    JobTimeout,
    error_for,
)

MeshLike = Any  # a path, bytes, a binary file object, or a trimesh.Trimesh (anything with .export)
HandLike = api.HandParams | dict[str, Any]
ProgressCallback = Callable[[float], None]
RETRY_STATUS = (429, 503)


@dataclass(frozen=True)
class RetryPolicy:
    """Retries of requests answered 429/503 (and, for reads, of connection failures).

    The pause before retry k (0-based) is ``min(max_s, base_s * 2**k)`` with +-25 % jitter, or the
    server's ``Retry-After`` when it is longer (capped at ``max_s``).
    """

    retries: int = 5
    base_s: float = 0.5
    max_s: float = 10.0

    def pause(self, attempt: int, retry_after: str | None) -> float:
        p = min(self.max_s, self.base_s * 2**attempt) * random.uniform(0.75, 1.25)
        if retry_after:
            try:
                p = max(p, min(self.max_s, float(retry_after)))
            except ValueError:
                pass
        return p


# ------------------------------------------------------------------------------ request building


def _mesh_bytes(mesh: MeshLike, fmt: str | None) -> tuple[bytes, str, str]:
    """(bytes, format, file name) of ``mesh``."""
    if isinstance(mesh, str | os.PathLike):
        p = Path(mesh)
        f = fmt or p.suffix.lstrip(".").lower()
        return p.read_bytes(), f, p.name
    if isinstance(mesh, bytes | bytearray | memoryview):
        if not fmt:
            raise ValueError(
                "mesh given as bytes: pass format= ('stl', 'obj', 'ply', 'off', 'glb')"
            )
        return bytes(mesh), fmt, f"mesh.{fmt}"
    if hasattr(mesh, "export"):  # trimesh.Trimesh, without importing trimesh here
        f = fmt or "stl"
        data = mesh.export(file_type=f)
        return (data.encode() if isinstance(data, str) else bytes(data)), f, f"mesh.{f}"
    if hasattr(mesh, "read"):
        data = mesh.read()
        name = Path(getattr(mesh, "name", "mesh")).name
        f = fmt or Path(name).suffix.lstrip(".").lower()
        if not f:
            raise ValueError("cannot tell the mesh format of a file object: pass format=")
        return bytes(data), f, name
    raise TypeError(f"mesh must be a path, bytes, a file object or a trimesh, not {type(mesh)!r}")


def _hands(hands: Sequence[HandLike]) -> list[dict[str, Any]]:
    out = []
    for h in hands:
        m = h if isinstance(h, api.HandParams) else api.HandParams.model_validate(h)
        out.append(m.model_dump(mode="json"))
    return out


def _multipart(mesh: MeshLike, fmt: str | None, params: dict[str, Any]) -> dict[str, Any]:
    data, f, name = _mesh_bytes(mesh, fmt)
    params = {**params, "format": f}
    return {
        "files": {"mesh": (name, data, "application/octet-stream")},
        "data": {"params": json.dumps(params)},
    }


def _object_params(gravity: Sequence[float], units: str) -> dict[str, Any]:
    return {"gravity": [float(x) for x in gravity], "units": units}


def _decode(resp: httpx.Response) -> Any:
    if resp.status_code >= 400:
        try:
            body = resp.json()
        except ValueError:
            body = resp.text
        raise error_for(resp.status_code, body)
    return resp.json()


def _headers(api_key: str | None) -> dict[str, str]:
    h = {"User-Agent": "forcegrasp-client"}
    if api_key:
        h["Authorization"] = f"Bearer {api_key}"
    return h


def _http_options(base_url: str, api_key: str | None, timeout_s: float) -> dict[str, Any]:
    """``httpx.Client`` / ``httpx.AsyncClient`` keyword arguments shared by both clients
    (``api_key`` None: ``FORCEGRASP_API_KEY`` from the env)."""
    key = api_key if api_key is not None else os.environ.get("FORCEGRASP_API_KEY")
    return {"base_url": base_url.rstrip("/"), "headers": _headers(key), "timeout": timeout_s}


def _retry_pause(
    retry: RetryPolicy, attempt: int, method: str, resp: httpx.Response | None
) -> float | None:
    """Seconds to wait before repeating a request, or None when it is not repeated.

    ``resp`` None: the connection failed. Reads are safe to repeat; a POST may have reached the
    server, so it is not. Otherwise answers 429/503 are repeated (``Retry-After`` respected)."""
    if attempt >= retry.retries:
        return None
    if resp is None:
        return retry.pause(attempt, None) if method == "GET" else None
    if resp.status_code in RETRY_STATUS:
        return retry.pause(attempt, resp.headers.get("retry-after"))
    return None


def _generate_params(
    gravity: Sequence[float],
    units: str,
    n: int,
    seed: int,
    method: str,
    return_maps: bool,
    score: bool,
    return_mesh: bool = False,
) -> dict[str, Any]:
    return {
        **_object_params(gravity, units),
        "n": int(n),
        "seed": int(seed),
        "method": method,
        "return_maps": bool(return_maps),
        "score": bool(score),
        "return_mesh": bool(return_mesh),
    }


def _has_meshes(res: Any) -> bool:
    return isinstance(res, api.GenerateResponse) and any(g.mesh is not None for g in res.grasps)


def _hands_params(
    gravity: Sequence[float], units: str, hands: Sequence[HandLike]
) -> dict[str, Any]:
    return {**_object_params(gravity, units), "hands": _hands(hands)}


def _jobs_params(status: str | None, limit: int) -> dict[str, Any]:
    params: dict[str, Any] = {"limit": limit}
    if status:
        params["status"] = status
    return params


_RESULT_MODELS: dict[str, type[BaseModel]] = {
    "labels": api.LabelResult,
    "grasps": api.GenerateResponse,
}


# ------------------------------------------------------------------------------------------- sync


class Job:
    """A queued job on the server. ``wait`` polls until it ends and returns its typed result."""

    def __init__(
        self,
        client: Client,
        job_id: str,
        record: api.Job | None = None,
        submitted: str | None = None,
    ) -> None:
        self.client, self.id, self.record = client, job_id, record
        self.submitted = submitted  # the status the server gave when it accepted the job

    def refresh(self) -> api.Job:
        self.record = self.client.job(self.id)
        return self.record

    @property
    def status(self) -> api.JobStatus:
        """The status of the last record fetched (fetched now if there is none yet)."""
        return (self.record or self.refresh()).status

    def cancel(self) -> api.Job:
        self.record = self.client.cancel_job(self.id)
        return self.record

    def wait(
        self,
        progress: ProgressCallback | None = None,
        timeout_s: float | None = None,
        poll_s: float = 0.5,
        *,
        timeout: float | None = None,
    ) -> Any:
        """Block until the job ends (at most ``timeout_s``; ``timeout=`` is its deprecated old
        name). Returns ``LabelResult`` or ``GenerateResponse``; raises ``JobFailed`` (failed or
        cancelled) or ``JobTimeout``."""
        waiting = _Waiting(self.id, progress, _timeout_s(timeout_s, timeout))
        while True:
            rec = self.refresh()
            if waiting.ended(rec):
                res = _job_result(rec)
                if _has_meshes(res):
                    res.use_hand(self.client.hand())
                return res
            time.sleep(poll_s)

    def __repr__(self) -> str:
        return _job_repr("Job", self.id, self.record, self.submitted)


def _job_repr(kind: str, job_id: str, record: api.Job | None, submitted: str | None) -> str:
    """``Job('id', running 40%)`` from the last record; before any, what the 202 said."""
    if record is not None:
        s = record.status.value
        if s == "running":
            s += f" {record.progress:.0%}"
        return f"{kind}({job_id!r}, {s})"
    if submitted:
        return f"{kind}({job_id!r}, {submitted} when submitted)"
    return f"{kind}({job_id!r}, status not fetched yet)"


def _timeout_s(timeout_s: float | None, timeout: float | None) -> float | None:
    """``timeout_s``, or the deprecated ``timeout=`` keyword (with a warning)."""
    if timeout is None:
        return timeout_s
    warnings.warn("wait(timeout=) is deprecated: use timeout_s=", DeprecationWarning, stacklevel=3)
    return timeout if timeout_s is None else timeout_s


class _Waiting:
    """The bookkeeping ``Job.wait`` and ``AsyncJob.wait`` share over successive job records."""

    def __init__(self, job_id: str, progress: ProgressCallback | None, timeout: float | None):
        self.job_id, self.progress, self.timeout = job_id, progress, timeout
        self.t0, self.last = time.monotonic(), -1.0

    def ended(self, rec: api.Job) -> bool:
        """Report a progress change; True once the job ended; ``JobTimeout`` past the timeout."""
        if self.progress is not None and rec.progress != self.last:
            self.last = rec.progress
            self.progress(rec.progress)
        if rec.status.finished:
            return True
        if self.timeout is not None and time.monotonic() - self.t0 > self.timeout:
            raise JobTimeout(f"job {self.job_id} still {rec.status.value} after {self.timeout} s")
        return False


def _job_result(rec: api.Job) -> Any:
    if rec.status != api.JobStatus.succeeded:
        raise JobFailed(rec)
    model = _RESULT_MODELS.get(rec.kind)
    return model.model_validate(rec.result) if model else rec.result


class Client:
    """Synchronous client. ``Client(base_url, api_key=None)``; use as a context manager or call
    ``close()``.

    Args:
        base_url: e.g. ``"http://127.0.0.1:8000"``.
        api_key: sent as ``Authorization: Bearer``; default ``FORCEGRASP_API_KEY`` from the env.
        timeout_s: per request (generation is synchronous for small ``n``: allow minutes).
        retry: the ``RetryPolicy`` for 429/503.
    """

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        api_key: str | None = None,
        timeout_s: float = 600.0,
        retry: RetryPolicy | None = None,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        self.retry = retry or RetryPolicy()
        self._hand: api.HandModel | None = None
        self._http = httpx.Client(
            **_http_options(base_url, api_key, timeout_s), transport=transport
        )

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _request(self, method: str, path: str, **kw: Any) -> httpx.Response:
        attempt = 0
        while True:
            try:
                resp = self._http.request(method, path, **kw)
            except httpx.TransportError as e:
                pause = _retry_pause(self.retry, attempt, method, None)
                if pause is None:
                    raise ConnectionFailed(f"{method} {path}: {type(e).__name__}: {e}") from e
            else:
                pause = _retry_pause(self.retry, attempt, method, resp)
                if pause is None:
                    return resp
            time.sleep(pause)
            attempt += 1

    def _json(self, method: str, path: str, **kw: Any) -> Any:
        return _decode(self._request(method, path, **kw))

    # ---- health
    def health(self) -> api.Health:
        return api.Health.model_validate(self._json("GET", "/v1/health"))

    def ready(self) -> api.Readiness:
        """Raises ``ServiceUnavailable`` (after the retries) when the service is not ready."""
        return api.Readiness.model_validate(self._json("GET", "/v1/ready"))

    def wait_ready(self, timeout_s: float = 120.0) -> api.Readiness:
        """Poll ``/v1/ready`` until it answers 200 (or raise the last error after ``timeout_s``)."""
        poll = _ReadyPoll(timeout_s)
        while (ready := poll.outcome(self._ready_answer())) is None:
            time.sleep(_READY_POLL_S)
        return ready

    def _ready_answer(self) -> httpx.Response | Exception:
        try:
            return self._http.get("/v1/ready")
        except httpx.TransportError as e:
            return e

    # ---- grasps
    def generate(
        self,
        mesh: MeshLike,
        n: int = 8,
        gravity: Sequence[float] = (0.0, 0.0, -1.0),
        seed: int = 0,
        *,
        units: str = "auto",
        method: str = api.DEFAULT_METHOD,
        return_maps: bool = False,
        score: bool = False,
        return_mesh: bool = False,
        format: str | None = None,
        wait: bool = True,
        progress: ProgressCallback | None = None,
    ) -> api.GenerateResponse:
        """``n`` grasps of ``mesh`` in its own frame. When the server queues the request (large
        ``n``), waits for the job (``wait=False``: returns the ``Job`` instead). ``return_mesh``:
        each grasp carries its hand vertices (``Grasp.hand_mesh()``, ``Grasp.save_ply()``)."""
        params = _generate_params(gravity, units, n, seed, method, return_maps, score, return_mesh)
        resp = self._request("POST", "/v1/grasps", **_multipart(mesh, format, params))
        body = _decode(resp)
        if resp.status_code == 202:
            job = Job(self, body["job_id"], submitted=body.get("status"))
            return job.wait(progress=progress) if wait else job  # type: ignore[return-value]
        res = api.GenerateResponse.model_validate(body)
        if _has_meshes(res):
            res.use_hand(self.hand())
        return res

    def hand(self, refresh: bool = False) -> api.HandModel:
        """``GET /v1/hand``: the served hand's faces, parts and names (fetched once, then cached;
        ``refresh``: ask again, e.g. after the server was restarted with another hand)."""
        if self._hand is None or refresh:
            self._hand = api.HandModel.model_validate(self._json("GET", "/v1/hand"))
        return self._hand

    def stability(
        self,
        mesh: MeshLike,
        hands: Sequence[HandLike],
        gravity: Sequence[float] = (0.0, 0.0, -1.0),
        *,
        units: str = "auto",
        format: str | None = None,
    ) -> api.StabilityResponse:
        """The evaluation suite's scores of ``hands`` (caller's frame, metres) on ``mesh``."""
        params = _hands_params(gravity, units, hands)
        body = self._json("POST", "/v1/stability", **_multipart(mesh, format, params))
        return api.StabilityResponse.model_validate(body)

    def submit_labels(
        self,
        mesh: MeshLike,
        hands: Sequence[HandLike],
        gravity: Sequence[float] = (0.0, 0.0, -1.0),
        *,
        units: str = "auto",
        format: str | None = None,
    ) -> Job:
        """Queue force labelling of ``hands`` on ``mesh``; ``.wait()`` gives a ``LabelResult``."""
        params = _hands_params(gravity, units, hands)
        body = self._json("POST", "/v1/labels", **_multipart(mesh, format, params))
        return Job(self, body["job_id"], submitted=body.get("status"))

    # ---- jobs
    def job(self, job_id: str) -> api.Job:
        return api.Job.model_validate(self._json("GET", f"/v1/jobs/{job_id}"))

    def get_job(self, job_id: str) -> Job:
        return Job(self, job_id, self.job(job_id))

    def cancel_job(self, job_id: str) -> api.Job:
        return api.Job.model_validate(self._json("DELETE", f"/v1/jobs/{job_id}"))

    def jobs(self, status: str | None = None, limit: int = 50) -> list[api.Job]:
        return api.JobList.model_validate(
            self._json("GET", "/v1/jobs", params=_jobs_params(status, limit))
        ).jobs


_READY_POLL_S = 0.25


class _ReadyPoll:
    """The bookkeeping ``Client.wait_ready`` and ``AsyncClient.wait_ready`` share."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s, self.t0 = timeout_s, time.monotonic()

    def outcome(self, answer: httpx.Response | Exception) -> api.Readiness | None:
        """``Readiness`` on a 200; None to poll again; past the timeout, raise the last error."""
        if isinstance(answer, httpx.Response) and answer.status_code == 200:
            return api.Readiness.model_validate(answer.json())
        if isinstance(answer, httpx.Response):
            err: Exception = error_for(answer.status_code, _safe_json(answer))
        else:
            err = ConnectionFailed(str(answer))
        if time.monotonic() - self.t0 > self.timeout_s:
            raise err
        return None


def _safe_json(resp: httpx.Response) -> Any:
    try:
        return resp.json()
    except ValueError:
        return resp.text


# ------------------------------------------------------------------------------------------ async


class AsyncJob:
    """``Job`` for ``AsyncClient``: ``await job.wait(progress=...)``."""

    def __init__(
        self,
        client: AsyncClient,
        job_id: str,
        record: api.Job | None = None,
        submitted: str | None = None,
    ) -> None:
        self.client, self.id, self.record = client, job_id, record
        self.submitted = submitted  # the status the server gave when it accepted the job

    def __repr__(self) -> str:
        return _job_repr("AsyncJob", self.id, self.record, self.submitted)

    async def refresh(self) -> api.Job:
        self.record = await self.client.job(self.id)
        return self.record

    @property
    def status(self) -> api.JobStatus:
        """The status of the last record fetched (``await refresh()`` for a fresh one); before any,
        the one the server answered when it accepted the job (``queued``)."""
        if self.record is not None:
            return self.record.status
        return api.JobStatus(self.submitted or api.JobStatus.queued.value)

    async def cancel(self) -> api.Job:
        self.record = await self.client.cancel_job(self.id)
        return self.record

    async def wait(
        self,
        progress: ProgressCallback | None = None,
        timeout_s: float | None = None,
        poll_s: float = 0.5,
        *,
        timeout: float | None = None,
    ) -> Any:
        """``Job.wait``, awaited."""
        waiting = _Waiting(self.id, progress, _timeout_s(timeout_s, timeout))
        while True:
            rec = await self.refresh()
            if waiting.ended(rec):
                res = _job_result(rec)
                if _has_meshes(res):
                    res.use_hand(await self.client.hand())
                return res
            await asyncio.sleep(poll_s)


class AsyncClient:
    """Asynchronous twin of ``Client`` (same arguments, ``await`` every call)."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        api_key: str | None = None,
        timeout_s: float = 600.0,
        retry: RetryPolicy | None = None,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        self.retry = retry or RetryPolicy()
        self._hand: api.HandModel | None = None
        self._http = httpx.AsyncClient(
            **_http_options(base_url, api_key, timeout_s), transport=transport
        )

    async def aclose(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    async def _request(self, method: str, path: str, **kw: Any) -> httpx.Response:
        attempt = 0
        while True:
            try:
                resp = await self._http.request(method, path, **kw)
            except httpx.TransportError as e:
                pause = _retry_pause(self.retry, attempt, method, None)
                if pause is None:
                    raise ConnectionFailed(f"{method} {path}: {type(e).__name__}: {e}") from e
            else:
                pause = _retry_pause(self.retry, attempt, method, resp)
                if pause is None:
                    return resp
            await asyncio.sleep(pause)
            attempt += 1

    async def _json(self, method: str, path: str, **kw: Any) -> Any:
        return _decode(await self._request(method, path, **kw))

    async def health(self) -> api.Health:
        return api.Health.model_validate(await self._json("GET", "/v1/health"))

    async def ready(self) -> api.Readiness:
        """Raises ``ServiceUnavailable`` (after the retries) when the service is not ready."""
        return api.Readiness.model_validate(await self._json("GET", "/v1/ready"))

    async def wait_ready(self, timeout_s: float = 120.0) -> api.Readiness:
        """Poll ``/v1/ready`` until it answers 200 (or raise the last error after ``timeout_s``)."""
        poll = _ReadyPoll(timeout_s)
        while (ready := poll.outcome(await self._ready_answer())) is None:
            await asyncio.sleep(_READY_POLL_S)
        return ready

    async def _ready_answer(self) -> httpx.Response | Exception:
        try:
            return await self._http.get("/v1/ready")
        except httpx.TransportError as e:
            return e

    async def generate(
        self,
        mesh: MeshLike,
        n: int = 8,
        gravity: Sequence[float] = (0.0, 0.0, -1.0),
        seed: int = 0,
        *,
        units: str = "auto",
        method: str = api.DEFAULT_METHOD,
        return_maps: bool = False,
        score: bool = False,
        return_mesh: bool = False,
        format: str | None = None,
        wait: bool = True,
        progress: ProgressCallback | None = None,
    ) -> api.GenerateResponse:
        params = _generate_params(gravity, units, n, seed, method, return_maps, score, return_mesh)
        resp = await self._request("POST", "/v1/grasps", **_multipart(mesh, format, params))
        body = _decode(resp)
        if resp.status_code == 202:
            job = AsyncJob(self, body["job_id"], submitted=body.get("status"))
            return await job.wait(progress=progress) if wait else job  # type: ignore[return-value]
        res = api.GenerateResponse.model_validate(body)
        if _has_meshes(res):
            res.use_hand(await self.hand())
        return res

    async def hand(self, refresh: bool = False) -> api.HandModel:
        """``GET /v1/hand`` (cached; see ``Client.hand``)."""
        if self._hand is None or refresh:
            self._hand = api.HandModel.model_validate(await self._json("GET", "/v1/hand"))
        return self._hand

    async def stability(
        self,
        mesh: MeshLike,
        hands: Sequence[HandLike],
        gravity: Sequence[float] = (0.0, 0.0, -1.0),
        *,
        units: str = "auto",
        format: str | None = None,
    ) -> api.StabilityResponse:
        params = _hands_params(gravity, units, hands)
        body = await self._json("POST", "/v1/stability", **_multipart(mesh, format, params))
        return api.StabilityResponse.model_validate(body)

    async def submit_labels(
        self,
        mesh: MeshLike,
        hands: Sequence[HandLike],
        gravity: Sequence[float] = (0.0, 0.0, -1.0),
        *,
        units: str = "auto",
        format: str | None = None,
    ) -> AsyncJob:
        params = _hands_params(gravity, units, hands)
        body = await self._json("POST", "/v1/labels", **_multipart(mesh, format, params))
        return AsyncJob(self, body["job_id"], submitted=body.get("status"))

    async def job(self, job_id: str) -> api.Job:
        return api.Job.model_validate(await self._json("GET", f"/v1/jobs/{job_id}"))

    async def get_job(self, job_id: str) -> AsyncJob:
        return AsyncJob(self, job_id, await self.job(job_id))

    async def cancel_job(self, job_id: str) -> api.Job:
        return api.Job.model_validate(await self._json("DELETE", f"/v1/jobs/{job_id}"))

    async def jobs(self, status: str | None = None, limit: int = 50) -> list[api.Job]:
        body = await self._json("GET", "/v1/jobs", params=_jobs_params(status, limit))
        return api.JobList.model_validate(body).jobs
