"""Fixtures that several test modules share."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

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


@pytest.fixture
def tiny_force_aware(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An untrained small generator saved as the configured checkpoint
    (``$FORCEGRASP_GENERATOR_CHECKPOINT``), ``force-aware`` and its checked variant registered in a
    registry copy that the test's end restores. Returns the checkpoint's path."""
    import torch

    from forcegrasp.model.force_bins import ForceBins
    from forcegrasp.model.generator import ForceAwareGenerator, GeneratorConfig, PointNet2Config
    from forcegrasp.model.generator.train import save_checkpoint
    from forcegrasp.model.methods import registry

    small = GeneratorConfig(
        hidden=32, pointnet=PointNet2Config(sa1=(64, 0.2, 16), sa2=(16, 0.4, 16))
    )
    torch.manual_seed(0)
    path = tmp_path / "gen.pt"
    save_checkpoint(path, ForceAwareGenerator(small), ForceBins())
    monkeypatch.setenv("FORCEGRASP_GENERATOR_CHECKPOINT", str(path))
    monkeypatch.setattr(registry, "_FACTORIES", dict(registry._FACTORIES))
    monkeypatch.setattr(registry, "_INSTANCES", dict(registry._INSTANCES))
    registry.register_force_aware()
    return path


@pytest.fixture(scope="session")
def layer() -> Any:
    """The embedded open hand, on one torch thread (as the service runs)."""
    import torch

    from forcegrasp.model.hand import HandLayer

    torch.set_num_threads(1)
    return HandLayer.default()


@pytest.fixture(scope="session")
def cube() -> Any:
    """A 6 cm cube, loaded as a grasp object."""
    import trimesh

    from forcegrasp.model.objects import load_object

    return load_object(trimesh.creation.box(extents=(0.06, 0.06, 0.06)))
