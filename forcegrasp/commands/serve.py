"""``forcegrasp serve``: the REST API and local queue workers in one command.

With no ``FORCEGRASP_REDIS_URL`` the queue and the job records are SQLite files under
``FORCEGRASP_DATA_DIR``: no other server is needed. Settings: ``forcegrasp.service.settings``.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default FORCEGRASP_WORKERS or 1; 0 = none, e.g. with Redis "
        "and separate `forcegrasp worker` machines)",
    )
    parser.add_argument("--data-dir", default=None, help="overrides FORCEGRASP_DATA_DIR")
    parser.add_argument("--redis-url", default=None, help="overrides FORCEGRASP_REDIS_URL")
    parser.add_argument(
        "--mano",
        default=None,
        metavar="MANO_RIGHT.pkl",
        help="serve grasps on this MANO file instead of the open hand (overrides "
        "FORCEGRASP_MANO_PATH; the workers get it too)",
    )
    parser.add_argument(
        "--print-settings", action="store_true", help="print the effective settings and exit"
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="load every method's models and reach the queue, print what was found, exit "
        "(0 when all is ready)",
    )


def _server_extra_missing(command: str) -> str | None:
    import importlib.util

    missing = [
        m for m in ("fastapi", "uvicorn", "huey", "torch") if importlib.util.find_spec(m) is None
    ]
    if missing:
        return (
            f"forcegrasp {command}: {', '.join(missing)} not installed; the service needs the "
            "server extra: pip install 'forcegrasp[server]'"
        )
    return None


def run(args: argparse.Namespace) -> int:
    from forcegrasp.service.settings import Settings, SettingsError

    if (why := _server_extra_missing("serve")) is not None:
        print(why, file=sys.stderr)
        return 2

    try:
        settings = Settings.from_env(
            data_dir=args.data_dir,
            redis_url=args.redis_url,
            workers=args.workers,
            mano_path=args.mano,
        )
    except SettingsError as e:
        print(f"forcegrasp serve: {e}", file=sys.stderr)
        return 2
    if args.print_settings:
        print(json.dumps(settings.describe(), indent=2))
        return 0
    if settings.mano_path is not None:  # a bad file fails here, not in every worker
        from forcegrasp.model.hand import io as hand_io

        try:
            hand_io.load_mano(settings.mano_path)
        except (OSError, ValueError) as e:
            print(f"forcegrasp serve: --mano / FORCEGRASP_MANO_PATH: {e}", file=sys.stderr)
            return 2
    if args.check:
        return _check(settings)

    import uvicorn

    from forcegrasp.service.app import create_app
    from forcegrasp.service.supervisor import WorkerPool

    def _exit_on_sigterm(signum: int, frame: object) -> None:
        raise SystemExit(0)

    # SIGTERM (`docker stop`): uvicorn shuts down gracefully, then re-raises the signal; end through
    # the `finally` below (local workers stopped) with status 0 instead of dying by it.
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    pool = WorkerPool(settings, settings.workers)
    pool.start()
    print(
        f"forcegrasp: API on http://{args.host}:{args.port} ({settings.backend} queue, "
        f"{settings.workers} local worker(s), data in {settings.data_dir}, hand "
        f"{settings.mano_path or 'anny-open-right (embedded)'})",
        file=sys.stderr,
    )
    try:
        uvicorn.run(
            create_app(settings),
            host=args.host,
            port=args.port,
            log_level=settings.log_level,
            timeout_graceful_shutdown=5,
        )
    finally:
        pool.stop()
    return 0


def _check(settings: object) -> int:
    """What ``/v1/ready`` would say, without starting a server."""
    import torch

    from forcegrasp.model import pipeline
    from forcegrasp.service.queue import Queue

    torch.set_num_threads(settings.torch_threads)  # type: ignore[attr-defined]
    hand = pipeline.use_hand(settings.mano_path)  # type: ignore[attr-defined]
    methods = pipeline.load_methods(list(settings.methods))  # type: ignore[attr-defined]
    caps = pipeline.capabilities()
    q = Queue(settings)  # type: ignore[arg-type]
    queue_ok = q.ping()
    q.close()
    report = {"hand": hand, "methods": methods, "capabilities": caps, "queue": queue_ok}
    print(json.dumps(report, indent=2))
    ok = queue_ok and all(v == "loaded" for v in methods.values()) and not any(caps.values())
    return 0 if ok else 1
