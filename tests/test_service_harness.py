"""Real processes for the service tests: ``forcegrasp serve`` (uvicorn on loopback), ``forcegrasp
worker`` processes and a ``redis-server``, each on a free loopback port, plus test meshes.

Nothing here is a mock: the tests talk HTTP to the real server, which queues on real huey
storage and runs real worker processes.
"""

from __future__ import annotations

import io
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, NoReturn

import httpx
import pytest

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _env(extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FORCEGRASP_")}
    env.update({"FORCEGRASP_TORCH_THREADS": "1", "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"})
    env.update(extra)
    return env


class Proc:
    """A child process with its output in a log file (shown when a test fails)."""

    def __init__(self, cmd: list[str], env: dict[str, str], log: Path) -> None:
        self.log_path = log
        self._log = open(log, "ab")
        self.p = subprocess.Popen(
            cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT, cwd=REPO
        )

    @property
    def pid(self) -> int:
        return self.p.pid

    def alive(self) -> bool:
        return self.p.poll() is None

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> None:
        if self.alive():
            self.p.send_signal(sig)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        self._log.close()

    def kill(self) -> None:
        if self.alive():
            self.p.send_signal(signal.SIGKILL)
            self.p.wait()

    def tail(self, n: int = 60) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""


class Server:
    """``forcegrasp serve`` on a free loopback port."""

    def __init__(
        self,
        data_dir: Path,
        workers: int = 0,
        env: dict[str, str] | None = None,
        args: list[str] | None = None,
    ) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.data_dir = data_dir
        self.env = _env({"FORCEGRASP_DATA_DIR": str(data_dir), **(env or {})})
        cmd = [
            sys.executable,
            "-m",
            "forcegrasp.cli",
            "serve",
            "--host",
            "127.0.0.1",
            "--port",
            str(self.port),
            "--workers",
            str(workers),
            *(args or []),
        ]
        self.proc = Proc(cmd, self.env, data_dir / f"serve-{self.port}.log")
        self.wait_health()

    def wait_health(self, timeout: float = 90.0) -> None:
        t0 = time.time()
        while time.time() - t0 < timeout:
            if not self.proc.alive():
                raise RuntimeError("server exited:\n" + self.proc.tail())
            try:
                if httpx.get(self.url + "/v1/health", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise RuntimeError("server did not come up:\n" + self.proc.tail())

    def wait_ready(
        self, timeout: float = 120.0, headers: dict[str, str] | None = None
    ) -> dict[str, Any]:
        """The 200 body of ``/v1/ready`` once the server is ready. Raises as soon as the models
        are loaded and it still answers 503 (a method or the queue is unavailable), and after
        ``timeout`` s: a server that never becomes ready is stopped and fails the test that started
        it."""
        t0, last = time.time(), None
        while time.time() - t0 < timeout:
            r = httpx.get(self.url + "/v1/ready", timeout=5, headers=headers)
            last = r.json()
            if r.status_code == 200:
                assert last["ready"] is True, last
                return last  # type: ignore[no-any-return]
            if "models_loaded" not in last.get("message", ""):
                self._fail(f"loaded but not ready: {last}")
            time.sleep(0.3)
        self._fail(f"not ready after {timeout} s: {last}")

    def _fail(self, why: str) -> NoReturn:
        """Stop the server (a fixture that raises never reaches its own stop) and raise."""
        tail = self.proc.tail()
        self.stop()
        raise RuntimeError(f"{why}\n{tail}")

    def stop(self) -> None:
        self.proc.stop()


class Worker:
    """``forcegrasp worker`` (one process) with the same settings as a server."""

    def __init__(self, env: dict[str, str], log: Path) -> None:
        cmd = [sys.executable, "-m", "forcegrasp.cli", "worker", "--workers", "1"]
        self.proc = Proc(cmd, env, log)

    def stop(self) -> None:
        self.proc.stop()


class RedisServer:
    """``redis-server`` on a free loopback port, no persistence."""

    def __init__(self, workdir: Path) -> None:
        binary = shutil.which("redis-server")
        if binary is None:
            pytest.skip(
                "redis-server is not installed (apt-get install redis-server; .ci/run does)"
            )
        self.port = free_port()
        self.url = f"redis://127.0.0.1:{self.port}/0"
        cmd = [
            binary,
            "--port",
            str(self.port),
            "--bind",
            "127.0.0.1",
            "--save",
            "",
            "--appendonly",
            "no",
            "--dir",
            str(workdir),
        ]
        self.proc = Proc(cmd, dict(os.environ), workdir / f"redis-{self.port}.log")
        import redis

        t0 = time.time()
        while time.time() - t0 < 20:
            try:
                if redis.Redis.from_url(self.url).ping():
                    return
            except redis.RedisError:
                time.sleep(0.1)
        raise RuntimeError("redis-server did not start:\n" + self.proc.tail())

    def stop(self) -> None:
        self.proc.stop(signal.SIGTERM)


# ----------------------------------------------------------------------------------------- meshes


def box_stl(size: tuple[float, float, float] = (0.06, 0.05, 0.08)) -> bytes:
    """A box (training shape), binary STL, metres."""
    import trimesh

    return bytes(trimesh.creation.box(size).export(file_type="stl"))


def cylinder_obj(radius: float = 0.035, height: float = 0.12) -> bytes:
    import trimesh

    m = trimesh.creation.cylinder(radius=radius, height=height, sections=32)
    return str(m.export(file_type="obj")).encode()


def mesh_files(data: bytes, name: str = "box.stl", params: str | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {"files": {"mesh": (name, io.BytesIO(data), "application/octet-stream")}}
    if params is not None:
        out["data"] = {"params": params}
    return out


def assert_error_shape(
    r: httpx.Response, status: int | tuple[int, ...], code: str | None = None
) -> dict[str, Any]:
    statuses = (status,) if isinstance(status, int) else status
    assert r.status_code in statuses, (r.status_code, r.text[:500])
    body = r.json()
    assert isinstance(body.get("code"), str) and body["code"], body
    assert isinstance(body.get("message"), str) and body["message"], body
    if code is not None:
        assert body["code"] == code, body
    return body  # type: ignore[no-any-return]
