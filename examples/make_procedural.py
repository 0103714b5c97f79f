"""Write the procedural example meshes of ``examples/`` (run from the repository root):

    .venv/bin/python examples/make_procedural.py

``cylinder_mm.stl``: a closed cylinder of radius 35 mm and height 120 mm, 32 sides, centred on the
origin with its axis along z, in MILLIMETRES (the service detects the units and answers in metres).
Binary STL, written with the standard library only, so the file is the same on every machine.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

HERE = Path(__file__).resolve().parent


def cylinder_triangles(
    radius: float, height: float, sides: int
) -> list[tuple[tuple[float, float, float], ...]]:
    """Outward-facing triangles of a closed cylinder (axis z, centred at 0)."""
    z0, z1 = -height / 2, height / 2
    ring = [
        (radius * math.cos(2 * math.pi * k / sides), radius * math.sin(2 * math.pi * k / sides))
        for k in range(sides)
    ]
    tris = []
    for k in range(sides):
        (xa, ya), (xb, yb) = ring[k], ring[(k + 1) % sides]
        tris.append(((xa, ya, z0), (xb, yb, z0), (xb, yb, z1)))
        tris.append(((xa, ya, z0), (xb, yb, z1), (xa, ya, z1)))
        tris.append(((0.0, 0.0, z1), (xa, ya, z1), (xb, yb, z1)))
        tris.append(((0.0, 0.0, z0), (xb, yb, z0), (xa, ya, z0)))
    return tris


def binary_stl(tris: list[tuple[tuple[float, float, float], ...]]) -> bytes:
    out = bytearray(b"forcegrasp examples/make_procedural.py".ljust(80, b" "))
    out += struct.pack("<I", len(tris))
    for a, b, c in tris:
        u = [b[i] - a[i] for i in range(3)]
        v = [c[i] - a[i] for i in range(3)]
        n = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
        norm = math.sqrt(sum(x * x for x in n)) or 1.0
        out += struct.pack("<12fH", *(x / norm for x in n), *a, *b, *c, 0)
    return bytes(out)


MESHES = {"cylinder_mm.stl": lambda: binary_stl(cylinder_triangles(35.0, 120.0, 32))}


def main() -> None:
    for name, make in MESHES.items():
        (HERE / name).write_bytes(make())
        print(f"wrote {HERE / name}")


if __name__ == "__main__":
    main()
