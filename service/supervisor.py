"""Local worker processes for ``forcegrasp serve`` (and ``forcegrasp worker --workers N``):
started as ``python -m forcegrasp.cli worker`` children and restarted when one dies."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
import time

from forcegrasp.service.settings import PREFIX, Settings

log = logging.getLogger("forcegrasp.supervisor")


def settings_env(settings: Settings) -> dict[str, str]:
    """The environment that gives a child process the same settings."""
    env = dict(os.environ)
    for k, v in settings.describe().items():
        raw = getattr(settings, k)
        if k == "api_keys" or raw is None:
            continue
        if isinstance(raw, tuple):
            env[PREFIX + k.upper()] = ",".join(raw)
        else:
            env[PREFIX + k.upper()] = str(raw)
        del v
    if settings.api_keys:
        env[PREFIX + "API_KEYS"] = ",".join(settings.api_keys)
    return env


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM it if the supervisor dies (Linux ``PR_SET_PDEATHSIG``),
    so a killed ``forcegrasp serve`` leaves no orphan workers."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)
        except OSError:
            pass


class WorkerPool:
    """``n`` worker child processes, each restarted (after a short pause) when it exits."""

    def __init__(self, settings: Settings, n: int) -> None:
        self.settings, self.n = settings, n
        self.procs: list[subprocess.Popen[bytes] | None] = [None] * n
        self.stopping = threading.Event()
        self.restarts = 0
        self._thread = threading.Thread(target=self._watch, name="worker-pool", daemon=True)

    def _spawn(self, i: int) -> None:
        cmd = [sys.executable, "-m", "forcegrasp.cli", "worker", "--workers", "1"]
        self.procs[i] = subprocess.Popen(
            cmd, env=settings_env(self.settings), preexec_fn=_die_with_parent
        )
        log.info("worker %d started, pid %d", i, self.procs[i].pid)  # type: ignore[union-attr]

    def start(self) -> None:
        for i in range(self.n):
            self._spawn(i)
        self._thread.start()

    def _watch(self) -> None:
        while not self.stopping.wait(0.5):
            for i, p in enumerate(self.procs):
                if p is not None and p.poll() is not None and not self.stopping.is_set():
                    log.warning(
                        "worker %d (pid %d) exited with %s; restarting", i, p.pid, p.returncode
                    )
                    self.restarts += 1
                    time.sleep(0.5)
                    self._spawn(i)

    def pids(self) -> list[int]:
        return [p.pid for p in self.procs if p is not None]

    def stop(self, timeout_s: float = 10.0) -> None:
        self.stopping.set()
        for p in self.procs:
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGINT)  # huey: finish the current task, then exit
        deadline = time.time() + timeout_s
        for p in self.procs:
            if p is None:
                continue
            try:
                p.wait(max(0.1, deadline - time.time()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
