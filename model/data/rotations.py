"""Seeded gravity directions, uniform over the sphere, one list per training object.

A "rotation" of an object in the data is the direction of gravity in the object's file frame: the
object is loaded with ``load_object(mesh, gravity=g)``, which turns ``g`` to -z by the least
rotation (``objects.frame.rotation_to_down``), so the network sees the object from that side.

Direction ``r`` of object ``name`` under ``seed`` is drawn from its own stream
``default_rng([seed, crc32(name), r])`` as a normalised 3-d standard normal (uniform over the
sphere), so adding objects or rotations later never changes the directions already drawn.
"""

from __future__ import annotations

import zlib

import numpy as np


def gravity_direction(name: str, rotation: int, seed: int = 0) -> np.ndarray:
    """(3,) float64 unit gravity direction ``rotation`` (>= 0) of object ``name`` (file frame)."""
    if rotation < 0:
        raise ValueError("rotation must be >= 0")
    key = zlib.crc32(name.encode("utf-8"))
    rng = np.random.default_rng([int(seed), key, int(rotation)])
    while True:
        v = rng.standard_normal(3)
        n = float(np.linalg.norm(v))
        if n > 1e-6:
            return v / n


def gravity_directions(name: str, count: int, seed: int = 0, first: int = 0) -> np.ndarray:
    """(count, 3) directions ``first .. first + count - 1`` of object ``name``."""
    return np.stack([gravity_direction(name, r, seed) for r in range(first, first + count)])


__all__ = ["gravity_direction", "gravity_directions"]
