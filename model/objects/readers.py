"""Strict readers of the simple mesh formats: OBJ, OFF, PLY (ASCII and binary) and STL.

Each reader turns the bytes of one file into ``(vertices (V, 3) float64, faces (F, 3) int64)`` in
the file's units, and refuses a file that does not match its own header or whose indices are out
of range. Errors speak of the file in its own terms: the line (1-based), the element (the 1st face
is face 1) and the index as it is written (1-based in OBJ, 0-based in OFF and PLY, as those formats
number vertices), never the text of a library. Polygons are split into triangle fans.

Header counts are trusted only after ``formats.check_header`` has bounded them by ``max_faces`` and
by the file's length, so nothing here allocates more than the file could describe.
"""

from __future__ import annotations

import struct

import numpy as np

from forcegrasp.model.objects.errors import (
    CorruptMeshError,
    FaceIndexError,
    TruncatedMeshError,
)

Arrays = tuple[np.ndarray, np.ndarray]


def _lines(data: bytes) -> list[str]:
    return data.decode("utf-8", errors="replace").splitlines()


def _ends_cut(data: bytes, line_no: int, n_lines: int) -> bool:
    """Is line ``line_no`` (1-based) the file's last one, with no line end after it?"""
    return line_no == n_lines and not data.endswith((b"\n", b"\r"))


def _fan(poly: list[int]) -> list[tuple[int, int, int]]:
    return [(poly[0], poly[i], poly[i + 1]) for i in range(1, len(poly) - 1)]


def _arrays(
    vertices: list[tuple[float, float, float]], faces: list[tuple[int, int, int]]
) -> Arrays:
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    return v, f


# ------------------------------------------------------------------------------------------ OBJ


def read_obj(data: bytes) -> Arrays:
    """OBJ: ``v x y z`` and ``f i j k ...`` lines (``i/t/n`` forms, negative = relative).

    A file whose last line has no line end and whose faces leave vertices unused is taken to be cut
    short (the cut may fall inside a number, leaving a face that looks whole)."""
    lines = _lines(data)
    n_lines = len(lines)
    verts: list[tuple[float, float, float]] = []
    faces_raw: list[tuple[int, list[int]]] = []  # (line, 1-based absolute indices)
    for ln, line in enumerate(lines, start=1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        tok = s.split()
        if tok[0] == "v":
            try:
                x, y, z = (float(t) for t in tok[1:4])
                if len(tok) < 4:
                    raise ValueError
            except ValueError:
                if _ends_cut(data, ln, n_lines):
                    raise TruncatedMeshError(
                        f"OBJ line {ln}: the file ends in the middle of a vertex", line=ln
                    ) from None
                raise CorruptMeshError(
                    f"OBJ line {ln}: a vertex needs three numbers (x y z), got {s[:80]!r}",
                    line=ln,
                ) from None
            verts.append((x, y, z))
        elif tok[0] == "f":
            idx: list[int] = []
            for t in tok[1:]:
                head = t.split("/", 1)[0]
                try:
                    i = int(head)
                except ValueError:
                    if _ends_cut(data, ln, n_lines):
                        raise TruncatedMeshError(
                            f"OBJ line {ln}: the file ends in the middle of a face", line=ln
                        ) from None
                    raise CorruptMeshError(
                        f"OBJ line {ln}: face vertex {t[:40]!r} is not an index", line=ln
                    ) from None
                if i == 0:
                    raise FaceIndexError(
                        f"OBJ line {ln}: face index 0 is invalid (OBJ numbers vertices from 1)",
                        line=ln,
                        index=0,
                    )
                if i < 0:  # relative to the vertices defined so far
                    j = len(verts) + 1 + i
                    if j < 1:
                        raise FaceIndexError(
                            f"OBJ line {ln}: face index {i} reaches before the first vertex "
                            f"({len(verts)} vertices are defined above it)",
                            line=ln,
                            index=i,
                        )
                    i = j
                idx.append(i)
            if len(idx) < 3:
                if _ends_cut(data, ln, n_lines):
                    raise TruncatedMeshError(
                        f"OBJ line {ln}: the file ends in the middle of a face", line=ln
                    )
                raise CorruptMeshError(
                    f"OBJ line {ln}: a face needs at least three vertices, got {len(idx)}",
                    line=ln,
                )
            faces_raw.append((ln, idx))
    n_v = len(verts)
    faces: list[tuple[int, int, int]] = []
    for ln, idx in faces_raw:
        for i in idx:
            if i > n_v:
                raise FaceIndexError(
                    f"OBJ line {ln}: face index {i} is past the last vertex (the file has "
                    f"{n_v} vertices, numbered from 1)",
                    line=ln,
                    index=i,
                    n_vertices=n_v,
                )
        faces.extend(_fan([i - 1 for i in idx]))
    v, f = _arrays(verts, faces)
    if faces_raw and not data.endswith((b"\n", b"\r")):
        # No line end after the last line: a cut inside a number still leaves a valid-looking
        # line. Vertices no face uses then say that faces are missing.
        unused = n_v - len(np.unique(f))
        if unused > 0:
            raise TruncatedMeshError(
                f"OBJ line {n_lines}: the file ends without a line end and {unused} of its "
                f"{n_v} vertices are used by no face: the file is cut short",
                line=n_lines,
                unused_vertices=int(unused),
            )
    return v, f


# ------------------------------------------------------------------------------------------ OFF


def read_off(data: bytes) -> Arrays:
    """OFF (and COFF/NOFF/...): counts, then one vertex per line, then ``n i j k ...`` faces."""
    lines = _lines(data)
    rows: list[tuple[int, list[str]]] = []
    for ln, line in enumerate(lines, start=1):
        tok = line.split("#", 1)[0].split()
        if tok:
            rows.append((ln, tok))
    if not rows or not rows[0][1][0].endswith("OFF"):
        raise CorruptMeshError("OFF file does not start with 'OFF'")
    head = rows[0][1][1:]
    k = 1
    if len(head) < 2:  # counts on the next line
        if len(rows) < 2:
            raise TruncatedMeshError("OFF file ends before its vertex and face counts")
        head = rows[1][1]
        k = 2
    try:
        nv, nf = int(head[0]), int(head[1])
    except (ValueError, IndexError):
        raise CorruptMeshError("OFF header has no vertex and face counts") from None
    body = rows[k:]
    verts: list[tuple[float, float, float]] = []
    for j in range(nv):
        if j >= len(body):
            raise TruncatedMeshError(
                f"OFF header declares {nv} vertices and {nf} faces, but the file ends after "
                f"vertex {j}",
                declared_vertices=nv,
                read_vertices=j,
            )
        ln, tok = body[j]
        try:
            if len(tok) < 3:
                raise ValueError
            verts.append((float(tok[0]), float(tok[1]), float(tok[2])))
        except ValueError:
            cut = j == len(body) - 1 and not data.endswith((b"\n", b"\r"))
            err = TruncatedMeshError if cut else CorruptMeshError
            raise err(
                f"OFF line {ln}: vertex {j + 1} needs three numbers, got {' '.join(tok)[:80]!r}"
                + (": the file is cut short" if cut else ""),
                line=ln,
            ) from None
    faces: list[tuple[int, int, int]] = []
    for j in range(nf):
        r = nv + j
        if r >= len(body):
            raise TruncatedMeshError(
                f"OFF header declares {nf} faces, but the file ends after face {j}",
                declared_faces=nf,
                read_faces=j,
            )
        ln, tok = body[r]
        try:
            n = int(tok[0])
            idx = [int(t) for t in tok[1 : 1 + n]]
        except ValueError:
            raise CorruptMeshError(
                f"OFF line {ln}: face {j + 1} is not a count followed by vertex indices", line=ln
            ) from None
        if len(idx) < n or n < 3:
            cut = r == len(body) - 1 and not data.endswith((b"\n", b"\r"))
            err = TruncatedMeshError if cut else CorruptMeshError
            raise err(
                f"OFF line {ln}: face {j + 1} declares {n} vertices but lists {len(idx)}",
                line=ln,
            )
        for i in idx:
            if not 0 <= i < nv:
                raise FaceIndexError(
                    f"OFF line {ln}: face {j + 1} refers to vertex {i}, but the file has {nv} "
                    f"vertices (numbered from 0)",
                    line=ln,
                    index=i,
                    n_vertices=nv,
                )
        faces.extend(_fan(idx))
    return _arrays(verts, faces)


# ------------------------------------------------------------------------------------------ STL


def is_binary_stl(data: bytes) -> bool:
    """A binary STL's length is exactly 84 + 50 x (the count in its header)."""
    return len(data) >= 84 and 84 + 50 * struct.unpack_from("<I", data, 80)[0] == len(data)


def read_stl(data: bytes) -> Arrays:
    """Binary STL (length must match its header count) or ASCII STL (``solid ... endsolid``)."""
    if is_binary_stl(data):
        n = struct.unpack_from("<I", data, 80)[0]
        rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
        tri = np.frombuffer(data, dtype=rec, count=n, offset=84)["v"].astype(np.float64)
        return tri.reshape(-1, 3), np.arange(3 * n, dtype=np.int64).reshape(-1, 3)
    return _read_stl_ascii(data)


def _read_stl_ascii(data: bytes) -> Arrays:
    lines = _lines(data)
    verts: list[tuple[float, float, float]] = []
    in_facet = 0
    facet_line = 0
    n_in = 0
    ended = False
    for ln, line in enumerate(lines, start=1):
        tok = line.split()
        if not tok:
            continue
        w = tok[0].lower()
        if w == "facet":
            in_facet, facet_line, n_in = 1, ln, 0
        elif w == "vertex":
            if not in_facet:
                raise CorruptMeshError(f"STL line {ln}: a vertex outside a facet", line=ln)
            try:
                if len(tok) < 4:
                    raise ValueError
                verts.append((float(tok[1]), float(tok[2]), float(tok[3])))
            except ValueError:
                if _ends_cut(data, ln, len(lines)):
                    break
                raise CorruptMeshError(
                    f"STL line {ln}: a vertex needs three numbers, got {line.strip()[:80]!r}",
                    line=ln,
                ) from None
            n_in += 1
        elif w == "endfacet":
            if n_in != 3:
                raise CorruptMeshError(
                    f"STL line {facet_line}: the facet has {n_in} vertices, not 3",
                    line=facet_line,
                )
            in_facet = 0
        elif w == "endsolid":
            ended = True
            break
    if in_facet or not ended:
        n_done = len(verts) // 3 - (1 if in_facet and n_in == 3 else 0)
        raise TruncatedMeshError(
            f"ASCII STL ends after {n_done} whole facets without 'endsolid': the file is cut short",
            read_faces=n_done,
        )
    n = len(verts) // 3
    return (
        _arrays(verts, [])
        if n == 0
        else (
            np.asarray(verts, dtype=np.float64),
            np.arange(3 * n, dtype=np.int64).reshape(-1, 3),
        )
    )


# ------------------------------------------------------------------------------------------ PLY

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


class _Element:
    def __init__(self, name: str, count: int) -> None:
        self.name = name
        self.count = count
        self.props: list[tuple[str, str, str | None]] = []  # (name, type, list count type)


def _ply_header(data: bytes) -> tuple[str, list[_Element], int]:
    end = data.find(b"end_header")
    if end < 0:
        raise TruncatedMeshError("PLY header has no end_header: the file is cut short")
    nl = data.find(b"\n", end)
    body_start = nl + 1 if nl >= 0 else len(data)
    fmt = "ascii"
    elements: list[_Element] = []
    for line in data[:end].decode("latin-1").splitlines():
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "format" and len(tok) >= 2:
            fmt = tok[1]
        elif tok[0] == "element" and len(tok) >= 3:
            elements.append(_Element(tok[1], int(tok[2])))
        elif tok[0] == "property" and elements:
            if tok[1] == "list" and len(tok) >= 5:
                elements[-1].props.append((tok[4], _PLY_TYPES[tok[3]], _PLY_TYPES[tok[2]]))
            elif len(tok) >= 3:
                elements[-1].props.append((tok[2], _PLY_TYPES[tok[1]], None))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise CorruptMeshError(f"PLY format {fmt!r} is not ascii or binary")
    return fmt, elements, body_start


def read_ply(data: bytes) -> Arrays:
    """PLY: the ``vertex`` element's x, y, z and the ``face`` element's index list."""
    fmt, elements, start = _ply_header(data)
    names = [e.name for e in elements]
    if "vertex" not in names:
        raise CorruptMeshError("PLY header declares no vertex element")
    vel = elements[names.index("vertex")]
    for c in ("x", "y", "z"):
        if c not in [p[0] for p in vel.props]:
            raise CorruptMeshError(f"PLY vertex element has no {c!r} property")
    if fmt == "ascii":
        verts, polys = _ply_ascii(data, start, elements)
    else:
        verts, polys = _ply_binary(data, start, elements, "<" if "little" in fmt else ">")
    nv = len(verts)
    if isinstance(polys, np.ndarray):  # all triangles, read at once
        bad = np.flatnonzero(((polys < 0) | (polys >= nv)).any(axis=1))
        if bad.size:
            j = int(bad[0])
            i = int(polys[j][(polys[j] < 0) | (polys[j] >= nv)][0])
            raise FaceIndexError(
                f"PLY face {j + 1} refers to vertex {i}, but the file has {nv} vertices "
                f"(numbered from 0)",
                face=j + 1,
                index=i,
                n_vertices=nv,
            )
        return verts, polys.astype(np.int64).reshape(-1, 3)
    faces: list[tuple[int, int, int]] = []
    for j, poly in enumerate(polys):
        if len(poly) < 3:
            raise CorruptMeshError(f"PLY face {j + 1} has {len(poly)} vertices, fewer than 3")
        for i in poly:
            if not 0 <= i < nv:
                raise FaceIndexError(
                    f"PLY face {j + 1} refers to vertex {i}, but the file has {nv} vertices "
                    f"(numbered from 0)",
                    face=j + 1,
                    index=int(i),
                    n_vertices=nv,
                )
        faces.extend(_fan(list(poly)))
    return verts, np.asarray(faces, dtype=np.int64).reshape(-1, 3)


def _face_prop(el: _Element) -> int:
    for k, p in enumerate(el.props):
        if p[2] is not None and p[0] in ("vertex_indices", "vertex_index"):
            return k
    for k, p in enumerate(el.props):
        if p[2] is not None:
            return k
    raise CorruptMeshError("PLY face element has no list of vertex indices")


def _ply_ascii(
    data: bytes, start: int, elements: list[_Element]
) -> tuple[np.ndarray, list[list[int]]]:
    rows = [r for r in data[start:].decode("latin-1").splitlines() if r.strip()]
    r = 0
    verts = np.zeros((0, 3))
    polys: list[list[int]] = []
    for el in elements:
        if r + el.count > len(rows):
            raise TruncatedMeshError(
                f"PLY header declares {el.count} {el.name} elements, but the file ends after "
                f"{len(rows) - r}",
                element=el.name,
                declared=el.count,
                read=len(rows) - r,
            )
        chunk = rows[r : r + el.count]
        r += el.count
        if el.name == "vertex":
            pos = [k for k, p in enumerate(el.props) if p[0] in ("x", "y", "z")]
            out = np.empty((el.count, 3))
            for j, row in enumerate(chunk):
                tok = row.split()
                try:
                    out[j] = [float(tok[k]) for k in pos]
                except (ValueError, IndexError):
                    raise CorruptMeshError(
                        f"PLY vertex {j + 1} is not {len(el.props)} numbers: {row.strip()[:80]!r}",
                        vertex=j + 1,
                    ) from None
            verts = out
        elif el.name == "face":
            fk = _face_prop(el)
            for j, row in enumerate(chunk):
                tok = row.split()
                try:
                    k = 0
                    for p in el.props[:fk]:  # scalar or list properties before the indices
                        k += 1 + int(tok[k]) if p[2] is not None else 1
                    n = int(tok[k])
                    idx = [int(t) for t in tok[k + 1 : k + 1 + n]]
                    if len(idx) < n:
                        raise ValueError
                except (ValueError, IndexError):
                    raise CorruptMeshError(
                        f"PLY face {j + 1} is not a count followed by that many indices: "
                        f"{row.strip()[:80]!r}",
                        face=j + 1,
                    ) from None
                polys.append(idx)
    return verts, polys


def _ply_binary(
    data: bytes, start: int, elements: list[_Element], endian: str
) -> tuple[np.ndarray, list[list[int]]]:
    off = start
    verts = np.zeros((0, 3))
    polys: list[list[int]] = []
    for el in elements:
        if all(p[2] is None for p in el.props):
            dt = np.dtype([(f"p{k}", endian + p[1]) for k, p in enumerate(el.props)])
            need = dt.itemsize * el.count
            if off + need > len(data):
                got = (len(data) - off) // dt.itemsize if dt.itemsize else 0
                raise TruncatedMeshError(
                    f"PLY header declares {el.count} {el.name} elements, but the file ends after "
                    f"{max(got, 0)}",
                    element=el.name,
                    declared=el.count,
                    read=max(got, 0),
                )
            arr = np.frombuffer(data, dtype=dt, count=el.count, offset=off)
            off += need
            if el.name == "vertex":
                cols = {p[0]: f"p{k}" for k, p in enumerate(el.props)}
                verts = np.stack([arr[cols[c]].astype(np.float64) for c in "xyz"], axis=1)
            continue
        fk = _face_prop(el) if el.name == "face" else -1
        fast = _ply_binary_triangles(data, off, el, endian) if el.name == "face" else None
        if fast is not None:
            tris, off = fast
            polys = tris  # type: ignore[assignment]
            continue
        for j in range(el.count):
            for k, (_, t, ct) in enumerate(el.props):
                if ct is None:
                    size = np.dtype(t).itemsize
                    if off + size > len(data):
                        raise _ply_cut(el, j)
                    off += size
                    continue
                csize = np.dtype(ct).itemsize
                if off + csize > len(data):
                    raise _ply_cut(el, j)
                n = int(np.frombuffer(data, dtype=endian + ct, count=1, offset=off)[0])
                off += csize
                isize = np.dtype(t).itemsize
                if off + n * isize > len(data):
                    raise _ply_cut(el, j)
                if k == fk:
                    idx = np.frombuffer(data, dtype=endian + t, count=n, offset=off)
                    polys.append([int(x) for x in idx])
                off += n * isize
    return verts, polys


def _ply_cut(el: _Element, j: int) -> TruncatedMeshError:
    return TruncatedMeshError(
        f"PLY header declares {el.count} {el.name} elements, but the file ends inside "
        f"{el.name} {j + 1}",
        element=el.name,
        declared=el.count,
        read=j,
    )


def _ply_binary_triangles(
    data: bytes, off: int, el: _Element, endian: str
) -> tuple[np.ndarray, int] | None:
    """The common case read at once: a face element holding only a list, every one of 3 indices."""
    if len(el.props) != 1:
        return None
    _, t, ct = el.props[0]
    assert ct is not None
    dt = np.dtype([("n", endian + ct), ("i", endian + t, 3)])
    if off + dt.itemsize * el.count > len(data):
        return None  # the slow walk says where it ends
    arr = np.frombuffer(data, dtype=dt, count=el.count, offset=off)
    if el.count and not (arr["n"] == 3).all():
        return None
    return arr["i"].astype(np.int64), off + dt.itemsize * el.count
