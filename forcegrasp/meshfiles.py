"""Triangle meshes as plain lists, standard library only (the SDK writes grasps without numpy).

``read_mesh`` reads STL (binary and ASCII), OBJ, OFF and PLY (ASCII and binary little-endian),
or takes anything with ``.vertices`` and ``.faces`` (a ``trimesh.Trimesh``), or a
``(vertices, faces)`` pair. ``write_ply`` writes one binary little-endian PLY with a colour per
vertex, the format every mesh viewer and ``trimesh.load`` read. Polygons are split into triangle
fans; STL's per-face corners are welded where they are exactly equal.

Vertices are ``list[tuple[float, float, float]]`` and faces ``list[tuple[int, int, int]]``
(0-based); units are whatever the file holds.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any

Vertex = tuple[float, float, float]
Face = tuple[int, int, int]
Colour = tuple[int, int, int]
READ_FORMATS = ("stl", "obj", "off", "ply")


class MeshFileError(ValueError):
    """A mesh file that cannot be read here (unknown format, malformed content)."""


# --------------------------------------------------------------------------------------- reading


def read_mesh(mesh: Any, format: str | None = None) -> tuple[list[Vertex], list[Face]]:
    """(vertices, faces) of ``mesh``: a path, bytes (with ``format``), a ``(vertices, faces)``
    pair, or an object with ``.vertices`` (V, 3) and ``.faces`` (F, 3) such as a trimesh."""
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        return _as_lists(mesh.vertices, mesh.faces)
    if isinstance(mesh, tuple | list) and len(mesh) == 2:
        return _as_lists(mesh[0], mesh[1])
    if isinstance(mesh, str | os.PathLike):
        p = Path(mesh)
        data = p.read_bytes()
        format = format or p.suffix.lstrip(".").lower()
    elif isinstance(mesh, bytes | bytearray | memoryview):
        data = bytes(mesh)
        if not format:
            raise MeshFileError("mesh given as bytes: pass its format ('stl', 'obj', 'off', 'ply')")
    else:
        raise TypeError(
            f"mesh must be a path, bytes, (vertices, faces) or a trimesh, not {type(mesh)!r}"
        )
    fmt = format.lower()
    readers = {"stl": _read_stl, "obj": _read_obj, "off": _read_off, "ply": _read_ply}
    if fmt not in readers:
        raise MeshFileError(
            f"cannot read {fmt!r} without numpy/trimesh here (readable: {', '.join(READ_FORMATS)});"
            " pass a trimesh.Trimesh or (vertices, faces) instead"
        )
    try:
        verts, faces = readers[fmt](data)
    except (struct.error, ValueError, IndexError, UnicodeDecodeError) as e:
        if isinstance(e, MeshFileError):
            raise
        raise MeshFileError(f"malformed {fmt.upper()} file: {type(e).__name__}: {e}") from e
    if not faces:
        raise MeshFileError(f"no triangles in the {fmt.upper()} data")
    n = len(verts)
    if any(not 0 <= i < n for f in faces for i in f):
        raise MeshFileError(f"a face refers to a vertex outside 0..{n - 1}")
    return verts, faces


def _as_lists(vertices: Any, faces: Any) -> tuple[list[Vertex], list[Face]]:
    v = vertices.tolist() if hasattr(vertices, "tolist") else vertices
    f = faces.tolist() if hasattr(faces, "tolist") else faces
    verts = [(float(a), float(b), float(c)) for a, b, c in v]
    tris = [(int(a), int(b), int(c)) for a, b, c in f]
    return verts, tris


def _fan(poly: Sequence[int]) -> list[Face]:
    return [(poly[0], poly[i], poly[i + 1]) for i in range(1, len(poly) - 1)]


def _read_stl(data: bytes) -> tuple[list[Vertex], list[Face]]:
    corners: list[Vertex] = []
    if len(data) >= 84:
        (count,) = struct.unpack_from("<I", data, 80)
        if len(data) == 84 + 50 * count:  # binary
            for i in range(count):
                vals = struct.unpack_from("<12f", data, 84 + 50 * i)
                corners += [vals[3:6], vals[6:9], vals[9:12]]  # type: ignore[list-item]
            return _weld(corners)
    text = data.decode("ascii", errors="strict")
    for line in text.splitlines():
        parts = line.split()
        if parts and parts[0] == "vertex":
            corners.append((float(parts[1]), float(parts[2]), float(parts[3])))
    if not corners or len(corners) % 3:
        raise MeshFileError("not an STL file (no facets)")
    return _weld(corners)


def _weld(corners: list[Vertex]) -> tuple[list[Vertex], list[Face]]:
    index: dict[Vertex, int] = {}
    ids = [index.setdefault(tuple(c), len(index)) for c in corners]  # type: ignore[arg-type]
    return list(index), [tuple(ids[i : i + 3]) for i in range(0, len(ids), 3)]  # type: ignore[misc]


def _read_obj(data: bytes) -> tuple[list[Vertex], list[Face]]:
    verts: list[Vertex] = []
    faces: list[Face] = []
    for line in data.decode("utf-8", errors="replace").splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            verts.append((float(parts[1]), float(parts[2]), float(parts[3])))
        elif parts[0] == "f":
            idx = []
            for tok in parts[1:]:
                i = int(tok.split("/")[0])
                idx.append(i - 1 if i > 0 else len(verts) + i)
            faces += _fan(idx)
    return verts, faces


def _tokens(data: bytes) -> list[str]:
    out = []
    for line in data.decode("ascii", errors="replace").splitlines():
        out += line.split("#", 1)[0].split()
    return out


def _read_off(data: bytes) -> tuple[list[Vertex], list[Face]]:
    tok = _tokens(data)
    if not tok or not tok[0].endswith("OFF"):
        raise MeshFileError("not an OFF file")
    nv, nf = int(tok[1]), int(tok[2])
    p = 4
    verts = [
        (float(tok[p + 3 * i]), float(tok[p + 3 * i + 1]), float(tok[p + 3 * i + 2]))
        for i in range(nv)
    ]
    p += 3 * nv
    faces: list[Face] = []
    for _ in range(nf):
        k = int(tok[p])
        faces += _fan([int(x) for x in tok[p + 1 : p + 1 + k]])
        p += 1 + k
    return verts, faces


_PLY_TYPES = {
    "char": "b", "int8": "b", "uchar": "B", "uint8": "B", "short": "h", "int16": "h",
    "ushort": "H", "uint16": "H", "int": "i", "int32": "i", "uint": "I", "uint32": "I",
    "float": "f", "float32": "f", "double": "d", "float64": "d",
}  # fmt: skip


def _read_ply(data: bytes) -> tuple[list[Vertex], list[Face]]:
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise MeshFileError("not a PLY file")
    body_at = data.index(b"\n", end) + 1
    fmt = ""
    elements: list[tuple[str, int, list[tuple[str, ...]]]] = []
    for line in data[:end].decode("ascii").splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "format":
            fmt = parts[1]
        elif parts[0] == "element":
            elements.append((parts[1], int(parts[2]), []))
        elif parts[0] == "property":
            elements[-1][2].append(tuple(parts[1:]))
    if fmt not in ("ascii", "binary_little_endian"):
        raise MeshFileError(f"PLY format {fmt!r} is not read here (ascii, binary_little_endian)")
    verts: list[Vertex] = []
    faces: list[Face] = []
    if fmt == "ascii":
        tok = data[body_at:].decode("ascii").split()
        pos = 0

        def take(kind: str) -> float:
            nonlocal pos
            pos += 1
            return float(tok[pos - 1]) if _PLY_TYPES[kind] in "fd" else int(tok[pos - 1])

    else:
        pos = body_at

        def take(kind: str) -> float:
            nonlocal pos
            code = "<" + _PLY_TYPES[kind]
            (v,) = struct.unpack_from(code, data, pos)
            pos += struct.calcsize(code)
            return v  # type: ignore[no-any-return]

    for name, count, props in elements:
        for _ in range(count):
            row: dict[str, Any] = {}
            for prop in props:
                if prop[0] == "list":
                    k = int(take(prop[1]))
                    row[prop[3]] = [int(take(prop[2])) for _ in range(k)]
                else:
                    row[prop[1]] = take(prop[0])
            if name == "vertex":
                verts.append((float(row["x"]), float(row["y"]), float(row["z"])))
            elif name == "face":
                faces += _fan(row.get("vertex_indices", row.get("vertex_index", [])))
    return verts, faces


# --------------------------------------------------------------------------------------- writing


def write_ply(
    path: str | os.PathLike[str],
    parts: Sequence[tuple[Sequence[Sequence[float]], Sequence[Sequence[int]], Colour]],
) -> Path:
    """Write the meshes ``parts`` — each ``(vertices (V, 3), faces (F, 3), rgb colour)`` — as one
    binary little-endian PLY (vertices ``x y z`` float32 and ``red green blue`` uchar; faces as
    int32 index lists), in the order given. Returns the path."""
    nv = sum(len(v) for v, _, _ in parts)
    nf = sum(len(f) for _, f, _ in parts)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by forcegrasp\n"
        f"element vertex {nv}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        f"element face {nf}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    out = bytearray(header.encode("ascii"))
    vert = struct.Struct("<3f3B")
    face = struct.Struct("<B3i")
    for verts, _, rgb in parts:
        for x, y, z in verts:
            out += vert.pack(x, y, z, *rgb)
    offset = 0
    for verts, faces, _ in parts:
        for a, b, c in faces:
            out += face.pack(3, a + offset, b + offset, c + offset)
        offset += len(verts)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(bytes(out))
    return p
