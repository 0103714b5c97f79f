"""``forcegrasp worker``: queue workers. With ``FORCEGRASP_REDIS_URL`` they can run on any machine
that reaches the Redis server; without it they share ``FORCEGRASP_DATA_DIR`` with ``forcegrasp
serve`` on the same machine."""

from __future__ import annotations

import argparse
import signal
import sys

from forcegrasp.commands.arguments import deprecated_alias


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="worker processes, one job at a time each (default 1)",
    )
    deprecated_alias(parser, "--processes", "--workers", type=int)
    parser.add_argument("--data-dir", default=None, help="overrides FORCEGRASP_DATA_DIR")
    parser.add_argument("--redis-url", default=None, help="overrides FORCEGRASP_REDIS_URL")


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except KeyboardInterrupt:  # stopped while still loading: nothing was running
        return 0


def _run(args: argparse.Namespace) -> int:
    import logging

    from forcegrasp.commands.serve import _server_extra_missing

    if (why := _server_extra_missing("worker")) is not None:
        print(why, file=sys.stderr)
        return 2

    from forcegrasp.service.settings import Settings, SettingsError

    try:
        settings = Settings.from_env(data_dir=args.data_dir, redis_url=args.redis_url)
    except SettingsError as e:
        print(f"forcegrasp worker: {e}", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=settings.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    if args.workers < 1:
        print("forcegrasp worker: --workers must be >= 1", file=sys.stderr)
        return 2
    if args.workers == 1:
        from forcegrasp.service.worker import run_worker

        return run_worker(settings)

    from forcegrasp.service.supervisor import WorkerPool

    pool = WorkerPool(settings, args.workers)
    pool.start()
    done = {"stop": False}

    def _stop(signum: int, frame: object) -> None:
        done["stop"] = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    while not done["stop"]:
        signal.pause()
    pool.stop()
    return 0
