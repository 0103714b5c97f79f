"""Fixtures that several test modules share."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from test_service_harness import RedisServer


@pytest.fixture(params=["sqlite", pytest.param("redis", marks=pytest.mark.redis)])
def backend(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[dict[str, str]]:
    """The queue backend's environment: SQLite (none needed) or a real redis-server on loopback."""
    if request.param == "sqlite":
        yield {}
        return
    r = RedisServer(tmp_path)
    try:
        yield {"FORCEGRASP_REDIS_URL": r.url}
    finally:
        r.stop()
