"""The service's configuration: one settings object, read from ``FORCEGRASP_*`` environment variables.

Every variable (defaults in brackets):

- ``FORCEGRASP_DATA_DIR`` [``./.data``]: queue storage (``queue.db``), job records (``jobs.db``)
  and caches, when Redis is not used.
- ``FORCEGRASP_REDIS_URL`` [unset]: e.g. ``redis://host:6379/0``. When set, the queue and the job
  records live in Redis and ``forcegrasp worker`` can run on any number of machines.
- ``FORCEGRASP_QUEUE_NAME`` [``forcegrasp``]: namespace of the queue and job keys.
- ``FORCEGRASP_API_KEYS`` [unset]: comma-separated keys; when set every route but ``/v1/health``
  needs ``Authorization: Bearer KEY`` or ``X-API-Key: KEY``.
- ``FORCEGRASP_MAX_UPLOAD_MB`` [50]: request body limit, enforced while the body streams in.
- ``FORCEGRASP_MAX_FACES`` [500000]: meshes with more faces are refused (``too_many_faces``, 413).
- ``FORCEGRASP_SYNC_MAX_N`` [8]: ``POST /v1/grasps`` with a larger ``n`` is queued (202).
- ``FORCEGRASP_SYNC_CONCURRENCY`` [0: auto]: synchronous requests computed at once by the API
  process. 0 (the default) takes the cores this process may run on divided by
  ``FORCEGRASP_TORCH_THREADS`` (at least 1; see ``default_sync_concurrency``): with one torch
  thread per request, one request per core. Measured in ``benchmarks/results/service_concurrency.md``.
- ``FORCEGRASP_SYNC_BACKLOG`` [8]: synchronous requests allowed to wait; beyond it: 429.
- ``FORCEGRASP_QUEUE_MAX`` [100]: queued + running jobs allowed; beyond it ``POST`` answers 429.
- ``FORCEGRASP_JOB_LEASE_S`` [30]: a running job's lease; the worker renews it every third of it.
- ``FORCEGRASP_JOB_MAX_ATTEMPTS`` [2]: runs of a job whose worker died before it is failed.
- ``FORCEGRASP_REAPER_INTERVAL_S`` [5]: how often expired leases are looked for.
- ``FORCEGRASP_JOB_TTL_S`` [604800]: finished jobs older than this are deleted (a week).
- ``FORCEGRASP_WORKERS`` [1]: worker processes ``forcegrasp serve`` starts (0: none).
- ``FORCEGRASP_METHODS`` [``all``]: comma-separated generation methods loaded at start (``all``:
  every registered one: ``force-aware`` (the default of a request that names none), its
  ablations ``avg-force`` and ``no-force``, the ``-ranked``, ``-checked`` and ``-held`` variants,
  ``physics``, ``physics-checked``, ``heuristic-wrap``, ``palm-under``). A list without
  ``force-aware`` serves only requests that name a method it holds.
- ``FORCEGRASP_MANO_PATH`` [unset]: a ``MANO_RIGHT.pkl`` (or smplx's ``.npz``) to serve grasps on
  instead of the embedded open hand (``forcegrasp serve --mano``); the answers name it (``"mano"``).
- ``FORCEGRASP_TORCH_THREADS`` [1]: torch intra-op threads per process.
- ``FORCEGRASP_LOG_LEVEL`` [``info``].
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

PREFIX = "FORCEGRASP_"


class SettingsError(ValueError):
    """A ``FORCEGRASP_*`` variable has a value that cannot be used."""


@dataclass(frozen=True)
class Settings:
    data_dir: Path = Path(".data")
    redis_url: str | None = None
    queue_name: str = "forcegrasp"
    api_keys: tuple[str, ...] = ()
    max_upload_mb: float = 50.0
    max_faces: int = 500_000
    sync_max_n: int = 8
    sync_concurrency: int = 0  # 0: default_sync_concurrency(torch_threads)
    sync_backlog: int = 8
    queue_max: int = 100
    job_lease_s: float = 30.0
    job_max_attempts: int = 2
    reaper_interval_s: float = 5.0
    job_ttl_s: float = 7 * 24 * 3600.0
    workers: int = 1
    methods: tuple[str, ...] = ("all",)
    mano_path: Path | None = None
    torch_threads: int = 1
    log_level: str = "info"
    extra: dict[str, str] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "data_dir", Path(self.data_dir).expanduser())
        object.__setattr__(self, "api_keys", tuple(self.api_keys))
        object.__setattr__(self, "methods", tuple(self.methods))
        if self.sync_concurrency == 0:
            object.__setattr__(
                self, "sync_concurrency", default_sync_concurrency(max(1, self.torch_threads))
            )
        if self.mano_path is not None:
            object.__setattr__(self, "mano_path", Path(self.mano_path).expanduser())

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)

    @property
    def backend(self) -> str:
        """``"redis"`` or ``"sqlite"``."""
        return "redis" if self.redis_url else "sqlite"

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, **overrides: object) -> Settings:
        """Read every ``FORCEGRASP_*`` variable; ``overrides`` (field names) win over the env."""
        env = os.environ if environ is None else environ
        values: dict[str, object] = {}
        for f in fields(cls):
            if f.name == "extra":
                continue
            raw = env.get(PREFIX + f.name.upper())
            if raw is None or raw == "":
                continue
            values[f.name] = _parse(f.name, raw, getattr(cls, f.name, None))
        values.update({k: v for k, v in overrides.items() if v is not None})
        s = cls(**values)  # type: ignore[arg-type]
        s.validate()
        return s

    def with_(self, **changes: object) -> Settings:
        s = replace(self, **changes)  # type: ignore[arg-type]
        s.validate()
        return s

    def validate(self) -> None:
        positive = {
            "max_upload_mb": self.max_upload_mb,
            "max_faces": self.max_faces,
            "sync_concurrency": self.sync_concurrency,
            "queue_max": self.queue_max,
            "job_lease_s": self.job_lease_s,
            "job_max_attempts": self.job_max_attempts,
            "reaper_interval_s": self.reaper_interval_s,
            "torch_threads": self.torch_threads,
        }
        for name, v in positive.items():
            if not v > 0:  # type: ignore[operator]
                raise SettingsError(f"{PREFIX}{name.upper()} must be positive, got {v!r}")
        for name in ("sync_max_n", "sync_backlog", "workers"):
            if getattr(self, name) < 0:
                raise SettingsError(f"{PREFIX}{name.upper()} must be >= 0")
        if not self.methods:
            raise SettingsError(f"{PREFIX}METHODS names no method")
        if self.mano_path is not None and not self.mano_path.is_file():
            raise SettingsError(f"{PREFIX}MANO_PATH (serve --mano): no such file: {self.mano_path}")

    def describe(self) -> dict[str, object]:
        """The settings with secrets masked, for logs and ``forcegrasp serve --print-settings``."""
        out: dict[str, object] = {}
        for f in fields(self):
            if f.name == "extra":
                continue
            v = getattr(self, f.name)
            if f.name == "api_keys":
                v = f"{len(v)} key(s)" if v else "none (open)"
            elif f.name == "redis_url" and v and "@" in v:
                v = v.split("://", 1)[0] + "://***@" + v.rsplit("@", 1)[1]
            out[f.name] = str(v) if isinstance(v, Path) else v
        return out


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity; ``os.cpu_count()`` where unknown)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def default_sync_concurrency(torch_threads: int = 1) -> int:
    """Synchronous requests at once when ``FORCEGRASP_SYNC_CONCURRENCY`` is 0 or unset: the
    usable cores divided by the torch threads each request uses, at least 1."""
    return max(1, usable_cores() // max(1, torch_threads))


def _parse(name: str, raw: str, default: object) -> object:
    try:
        if name in ("api_keys", "methods"):
            return tuple(x.strip() for x in raw.split(",") if x.strip())
        if name in ("data_dir", "mano_path"):
            return Path(raw).expanduser()
        if isinstance(default, bool):
            return raw.strip().lower() in ("1", "true", "yes", "on")
        if isinstance(default, int):
            return int(raw)
        if isinstance(default, float):
            return float(raw)
        return raw
    except ValueError as e:
        raise SettingsError(f"{PREFIX}{name.upper()}={raw!r}: {e}") from e
