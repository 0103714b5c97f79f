"""Small generator configurations the tests share: a few thousand weights, seconds on a CPU."""

from __future__ import annotations

from forcegrasp.model.generator import GeneratorConfig, PointNet2Config

TINY_GENERATOR = GeneratorConfig(
    hidden=32, pointnet=PointNet2Config(sa1=(64, 0.2, 16), sa2=(16, 0.4, 16))
)
"""The tiny force-aware generator of the generator, method and quality tests."""
