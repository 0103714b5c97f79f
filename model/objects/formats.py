"""Reading mesh files: format detection, header checks before parsing, and parsing to raw arrays.

Supported: OBJ, STL (binary and ASCII), PLY, OFF, GLB and glTF (scenes are merged into one mesh with
their node transforms applied). The job of this module is to turn *untrusted* input into
``(vertices (V, 3) float64, faces (F, 3) int64)`` or raise a :class:`MeshError`.

Bounded memory: before anything is parsed, the face (and vertex) counts the file *claims* are read
from its header where the format has one (binary STL, PLY, OFF, GLB/glTF accessors) or counted
cheaply in the bytes (ASCII STL, OBJ), and checked against ``max_faces`` and against the file size.
So a 100-byte file that declares 10^9 faces, or a GLB whose accessors declare gigabytes, fails in
microseconds without allocating them. A path whose file is larger than any mesh within the limit
could be is refused before it is read.

Length: past the project's ~600 lines on purpose. The six readers share the claimed-count checks
and the error codes of untrusted input; one file keeps that boundary in one place (a split per
format is possible if a reader grows).
"""

from __future__ import annotations

import base64
import io
import json
import logging
import os
import re
import struct
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import trimesh

from forcegrasp.model.objects import readers
from forcegrasp.model.objects.errors import (
    CorruptMeshError,
    EmptyMeshError,
    FaceIndexError,
    TooManyFacesError,
    TruncatedMeshError,
    UnknownFormatError,
)

log = logging.getLogger(__name__)

FORMATS: tuple[str, ...] = ("obj", "stl", "ply", "off", "glb", "gltf")
_EXTENSIONS = {f: f for f in FORMATS} | {"stl_ascii": "stl"}

# The largest file a mesh within the face limit can plausibly take: ASCII STL is the most verbose
# format at about 250 bytes per triangle; 400 leaves room for comments and wide number formats.
BYTES_PER_FACE_LIMIT = 400
# A mesh with F triangles has about F / 2 vertices; allow unshared ones (3 F) and slack.
VERTICES_PER_FACE_LIMIT = 4


@dataclass(frozen=True)
class RawMesh:
    """Parsed, unrepaired geometry in the file's own units.

    Attributes:
        vertices: (V, 3) float64 as written in the file (caller units).
        faces: (F, 3) int64 triangle indices into ``vertices``.
        file_type: the format it was read as (one of ``FORMATS``).
        name: label taken from the file name, or ``"object"``.
    """

    vertices: np.ndarray
    faces: np.ndarray
    file_type: str
    name: str


def normalise_file_type(file_type: str | None) -> str | None:
    """Lower-case, strip a leading dot; ``None`` stays ``None``. Raises for unsupported types."""
    if file_type is None:
        return None
    ft = file_type.lower().lstrip(".")
    if ft not in _EXTENSIONS:
        raise UnknownFormatError(
            f"unsupported mesh format {file_type!r}; supported: {', '.join(FORMATS)}",
            file_type=file_type,
        )
    return _EXTENSIONS[ft]


def sniff_format(data: bytes) -> str | None:
    """Guess the format from the first bytes (``None`` if nothing fits)."""
    head = data[:4096]
    if head[:4] == b"glTF":
        return "glb"
    stripped = head.lstrip()
    if stripped[:3].lower() == b"ply":
        return "ply"
    if re.match(rb"^(ST)?C?N?4?OFF\b", stripped):
        return "off"
    if len(data) >= 84:
        (n,) = struct.unpack_from("<I", data, 80)
        if 84 + 50 * n == len(data):
            return "stl"
    if stripped[:5].lower() == b"solid":
        return "stl"
    if stripped[:1] == b"{" and b'"asset"' in data[:65536]:
        return "gltf"
    if re.search(rb"(?m)^[ \t]*v[ \t]+[-+.0-9]", data[:65536]):
        return "obj"
    return None


# Files that are plainly something else, named as a mesh by mistake.
_FOREIGN_MAGIC: tuple[tuple[bytes, str], ...] = (
    (b"\x89PNG\r\n\x1a\n", "a PNG image"),
    (b"\xff\xd8\xff", "a JPEG image"),
    (b"GIF8", "a GIF image"),
    (b"%PDF", "a PDF document"),
    (b"PK\x03\x04", "a ZIP archive"),
    (b"\x1f\x8b", "a gzip archive"),
    (b"\x7fELF", "an executable"),
)


def foreign_file(data: bytes) -> str | None:
    """What a file that is plainly not a mesh is (``"a PNG image"``, ...), from its first bytes."""
    for magic, what in _FOREIGN_MAGIC:
        if data.startswith(magic):
            return what
    return None


def read_source(
    source: str | os.PathLike[str] | bytes | bytearray | memoryview | BinaryIO,
    file_type: str | None,
    max_faces: int,
) -> tuple[bytes, str, str, Path | None]:
    """Bytes, format, name and (for paths) the path of ``source``.

    The file size is checked against ``max_faces`` before a path is read.
    """
    path: Path | None = None
    name = "object"
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
    elif isinstance(source, (str, os.PathLike)):
        if isinstance(source, str) and ("\n" in source or len(source) > 4096):
            raise TypeError("a str source is a file path; pass the file's content as bytes")
        path = Path(source)
        if not path.is_file():
            raise FileNotFoundError(f"no such mesh file: {path}")
        size = path.stat().st_size
        _check_byte_size(size, max_faces)
        data = path.read_bytes()
        name = path.stem
        if file_type is None and path.suffix:
            try:
                file_type = normalise_file_type(path.suffix)
            except UnknownFormatError:
                file_type = None  # fall back to sniffing, e.g. ".mesh" holding OBJ text
    elif hasattr(source, "read"):
        raw = source.read()
        data = raw.encode() if isinstance(raw, str) else bytes(raw)
        fname = getattr(source, "name", None)
        if isinstance(fname, str):
            name = Path(fname).stem or name
            if file_type is None and Path(fname).suffix:
                try:
                    file_type = normalise_file_type(Path(fname).suffix)
                except UnknownFormatError:
                    file_type = None
    else:
        raise TypeError(
            f"source must be a path, bytes, a binary file object or a trimesh.Trimesh, "
            f"not {type(source).__name__}"
        )
    _check_byte_size(len(data), max_faces)
    if not data.strip():
        raise EmptyMeshError("the mesh file is empty", n_bytes=len(data))
    ft = normalise_file_type(file_type) or sniff_format(data)
    foreign = foreign_file(data)
    if foreign is not None:
        named = f" (given as {ft.upper()})" if ft else ""
        raise UnknownFormatError(f"the file is {foreign}, not a mesh{named}", n_bytes=len(data))
    if ft is None:
        raise UnknownFormatError(
            "could not recognise the mesh format; pass file_type= one of " + ", ".join(FORMATS),
            n_bytes=len(data),
        )
    return data, ft, name, path


def _check_byte_size(n_bytes: int, max_faces: int) -> None:
    limit = BYTES_PER_FACE_LIMIT * max_faces + (1 << 20)
    if n_bytes > limit:
        raise TooManyFacesError(
            f"file of {n_bytes} bytes is larger than any mesh within the limit of "
            f"{max_faces} faces can be ({limit} bytes)",
            n_bytes=n_bytes,
            max_faces=max_faces,
        )


# ----------------------------------------------------------------------------------------------
# Header checks (before parsing)


def check_header(data: bytes, file_type: str, max_faces: int, base_dir: Path | None) -> None:
    """Raise if the header claims more faces than ``max_faces`` or is inconsistent with the size."""
    if file_type == "stl":
        _check_stl(data, max_faces)
    elif file_type == "ply":
        _check_ply(data, max_faces)
    elif file_type == "off":
        _check_off(data, max_faces)
    elif file_type == "obj":
        n = data.count(b"\nf ") + data.count(b"\nf\t") + int(data[:2] in (b"f ", b"f\t"))
        _limit_faces(n, max_faces, "OBJ face lines")
    elif file_type == "glb":
        doc, bin_len = _glb_json(data)
        _check_gltf(doc, bin_len, max_faces, base_dir)
    elif file_type == "gltf":
        doc = _json_doc(data, "glTF")
        _check_gltf(doc, None, max_faces, base_dir)


def _limit_faces(n: int, max_faces: int, what: str) -> None:
    if n > max_faces:
        raise TooManyFacesError(
            f"{what}: {n} faces, more than the limit of {max_faces}",
            n_faces=int(n),
            max_faces=max_faces,
        )


def _limit_vertices(n: int, max_faces: int, what: str) -> None:
    limit = VERTICES_PER_FACE_LIMIT * max_faces
    if n > limit:
        raise TooManyFacesError(
            f"{what}: {n} vertices, more than a mesh within the limit of {max_faces} faces needs",
            n_vertices=int(n),
            max_faces=max_faces,
        )


def _check_stl(data: bytes, max_faces: int) -> None:
    """Binary when the length matches the header count, ASCII when it reads as text facets; the
    count is checked against the length *before* the face limit, so bytes that are not an STL are
    called that, not a mesh too large."""
    if readers.is_binary_stl(data):
        (n,) = struct.unpack_from("<I", data, 80)
        _limit_faces(n, max_faces, "binary STL header")
        return
    head = data.lstrip()[:4096]
    if head[:5].lower() == b"solid" and (b"facet" in head or b"endsolid" in head):
        _limit_faces(data.count(b"endfacet"), max_faces, "ASCII STL")
        return
    if len(data) < 84:
        raise CorruptMeshError(
            f"not an STL file: {len(data)} bytes is shorter than a binary STL header (84 bytes) "
            "and the text is not an ASCII STL ('solid', 'facet ...')",
            n_bytes=len(data),
        )
    (n,) = struct.unpack_from("<I", data, 80)
    need = 84 + 50 * n
    whole = (len(data) - 84) // 50
    if need > len(data) and n <= max_faces:
        raise TruncatedMeshError(
            f"binary STL header declares {n} triangles ({need} bytes) but the file has "
            f"{len(data)} bytes ({whole} whole triangles): it is cut short",
            n_faces=int(n),
            n_bytes=len(data),
        )
    raise CorruptMeshError(
        f"not an STL file: the text is not an ASCII STL, and as a binary STL its header's "
        f"count of {n} triangles needs {need} bytes where the file has {len(data)}",
        n_faces=int(n),
        n_bytes=len(data),
    )


_PLY_SIZES = {
    "char": 1, "int8": 1, "uchar": 1, "uint8": 1,
    "short": 2, "int16": 2, "ushort": 2, "uint16": 2,
    "int": 4, "int32": 4, "uint": 4, "uint32": 4, "float": 4, "float32": 4,
    "double": 8, "float64": 8,
}  # fmt: skip


def _check_ply(data: bytes, max_faces: int) -> None:
    end = data.find(b"end_header", 0, 1 << 16)
    if end < 0:
        raise CorruptMeshError("PLY header has no end_header within its first 64 KiB")
    header = data[:end].decode("latin-1").splitlines()
    body_start = data.find(b"\n", end) + 1
    body = len(data) - body_start if body_start > 0 else 0
    fmt = "ascii"
    elements: list[list[Any]] = []  # [name, count, fixed_bytes, min_list_bytes]
    for line in header:
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "format" and len(tok) >= 2:
            fmt = tok[1]
        elif tok[0] == "element" and len(tok) >= 3:
            try:
                count = int(tok[2])
            except ValueError:
                raise CorruptMeshError(f"PLY element count is not an integer: {line!r}") from None
            if count < 0:
                raise CorruptMeshError(f"PLY element count is negative: {line!r}")
            elements.append([tok[1], count, 0, 0])
        elif tok[0] == "property" and elements:
            if len(tok) >= 5 and tok[1] == "list":
                c, i = _PLY_SIZES.get(tok[2]), _PLY_SIZES.get(tok[3])
                if c is None or i is None:
                    raise CorruptMeshError(f"PLY property has an unknown type: {line!r}")
                elements[-1][3] += c + 3 * i if elements[-1][0] == "face" else c
            elif len(tok) >= 3:
                s = _PLY_SIZES.get(tok[1])
                if s is None:
                    raise CorruptMeshError(f"PLY property has an unknown type: {line!r}")
                elements[-1][2] += s
    counts = {e[0]: e[1] for e in elements}
    _limit_faces(counts.get("face", 0), max_faces, "PLY header")
    _limit_vertices(counts.get("vertex", 0), max_faces, "PLY header")
    if fmt.startswith("binary"):
        need = sum(e[1] * (e[2] + e[3]) for e in elements)
    else:  # ASCII: at least one digit and a separator per value
        need = sum(e[1] * 2 for e in elements)
    if need > body:
        declared = ", ".join(f"{c} {n}" for n, c in counts.items())
        raise TruncatedMeshError(
            f"PLY header declares {declared} elements, needing at least {need} bytes after the "
            f"header, but the file has {body}: it is cut short",
            n_bytes=len(data),
        )


def _check_off(data: bytes, max_faces: int) -> None:
    text = data[:4096].decode("latin-1")
    tokens: list[str] = []
    for line in text.splitlines():
        line = line.split("#", 1)[0]
        tokens.extend(line.split())
        if len(tokens) >= 4:
            break
    if not tokens or not tokens[0].endswith("OFF"):
        raise CorruptMeshError("OFF file does not start with 'OFF'")
    try:
        nv, nf = int(tokens[1]), int(tokens[2])
    except (IndexError, ValueError):
        raise CorruptMeshError("OFF header has no vertex and face counts") from None
    if nv < 0 or nf < 0:
        raise CorruptMeshError(f"OFF header has negative counts ({nv}, {nf})")
    _limit_faces(nf, max_faces, "OFF header")
    _limit_vertices(nv, max_faces, "OFF header")
    need = 6 * nv + 8 * nf  # "0 0 0\n", "3 0 1 2\n"
    if need > len(data):
        raise TruncatedMeshError(
            f"OFF header declares {nv} vertices and {nf} faces (at least {need} bytes) but the file "
            f"has {len(data)} bytes: it is cut short",
            n_bytes=len(data),
        )


def _json_doc(text: bytes, what: str) -> Any:
    """The parsed JSON, or an error that says where (line, column) the text stops being JSON."""
    try:
        return json.loads(text)
    except UnicodeDecodeError:
        raise CorruptMeshError(f"{what} is not UTF-8 text") from None
    except json.JSONDecodeError as e:
        # An unterminated string runs to the end of the text: both mean the text stops early.
        if len(text.rstrip()) - e.pos <= 1 or e.msg.startswith("Unterminated string"):
            raise TruncatedMeshError(
                f"{what} ends at line {e.lineno}, column {e.colno} before its JSON document "
                "does: the file is cut short",
                line=e.lineno,
            ) from None
        raise CorruptMeshError(
            f"{what} is not valid JSON at line {e.lineno}, column {e.colno} ({e.msg.lower()})",
            line=e.lineno,
            column=e.colno,
        ) from None


def _glb_json(data: bytes) -> tuple[dict[str, Any], int]:
    if len(data) < 20:
        raise CorruptMeshError(f"GLB of {len(data)} bytes is too short for its header")
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != b"glTF":
        raise CorruptMeshError("GLB magic is not 'glTF'")
    if version != 2:
        raise CorruptMeshError(f"GLB version {version} is not supported (only glTF 2.0)")
    if length > len(data):
        raise TruncatedMeshError(
            f"GLB header declares {length} bytes but the file has {len(data)}: it is cut short",
            n_bytes=len(data),
        )
    jlen, jtype = struct.unpack_from("<II", data, 12)
    if jtype != 0x4E4F534A or 20 + jlen > length:
        raise CorruptMeshError("GLB first chunk is not a JSON chunk within the file")
    doc = _json_doc(data[20 : 20 + jlen], "GLB JSON chunk")
    bin_len = 0
    off = 20 + jlen
    off += (-off) % 4
    if off + 8 <= length:
        blen, btype = struct.unpack_from("<II", data, off)
        if btype == 0x004E4942:
            if off + 8 + blen > length:
                raise TruncatedMeshError(
                    f"GLB binary chunk declares {blen} bytes past the end of the file"
                )
            bin_len = blen
    if not isinstance(doc, dict):
        raise CorruptMeshError("GLB JSON chunk is not an object")
    return doc, bin_len


_GLTF_COMPONENT = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_GLTF_TYPE = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def _int(x: Any, what: str) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or x < 0:
        raise CorruptMeshError(f"glTF {what} is not a non-negative integer: {x!r}")
    return x


# Accessors without a bufferView are zero-filled by readers: allowed up to this many times the
# bytes of the file's buffers (plus 1 MiB), so a small file cannot make the reader allocate much.
UNBACKED_ACCESSOR_FACTOR = 4


def _check_sparse(
    sparse: Any, i: int, count: int, elem_bytes: int, views: list[Any], view_len: list[int]
) -> None:
    """A sparse accessor's own count and its indices / values views against real sizes."""
    n = _int(sparse.get("count", 0), f"accessors[{i}].sparse.count")
    if n > count:
        raise CorruptMeshError(
            f"glTF accessor {i} is sparse with {n} values, more than its {count} elements"
        )
    for part, size in (("indices", None), ("values", elem_bytes)):
        sub = sparse.get(part)
        if n == 0 and sub is None:
            continue
        if not isinstance(sub, dict):
            raise CorruptMeshError(f"glTF accessor {i} is sparse without {part}")
        vi = _int(sub.get("bufferView", -1), f"accessors[{i}].sparse.{part}.bufferView")
        if vi >= len(view_len):
            raise CorruptMeshError(f"glTF accessor {i} sparse {part} refer to a missing bufferView")
        if size is None:
            size = _GLTF_COMPONENT.get(int(sub.get("componentType") or 0), 0)
            if size == 0:
                raise CorruptMeshError(f"glTF accessor {i} sparse indices have an unknown type")
        off = _int(sub.get("byteOffset", 0), f"accessors[{i}].sparse.{part}.byteOffset")
        if off + n * size > view_len[vi]:
            raise CorruptMeshError(
                f"glTF accessor {i} sparse {part} declare {n} entries ({n * size} bytes) but "
                f"their bufferView has {view_len[vi]}"
            )


def _check_gltf(doc: Any, bin_len: int | None, max_faces: int, base_dir: Path | None) -> None:
    """Check buffers, views and accessors against real sizes, and count triangles per instance."""
    if not isinstance(doc, dict):
        raise CorruptMeshError("glTF document is not a JSON object")
    try:
        buffers = doc.get("buffers", [])
        sizes: list[int] = []
        for i, b in enumerate(buffers):
            declared = _int(b.get("byteLength", 0), f"buffers[{i}].byteLength")
            uri = b.get("uri")
            if uri is None:
                avail = bin_len if (bin_len is not None and i == 0) else -1
            elif isinstance(uri, str) and uri.startswith("data:"):
                payload = uri.split(",", 1)[1] if "," in uri else ""
                avail = len(payload) * 3 // 4
            elif base_dir is not None and isinstance(uri, str):
                p = (base_dir / uri).resolve()
                avail = p.stat().st_size if p.is_file() else -1
            else:
                avail = -1
            if avail < 0:
                raise CorruptMeshError(
                    f"glTF buffer {i} ({uri!r}) is not available (external files can only be "
                    "resolved when loading from a path)"
                )
            if declared > avail:
                raise CorruptMeshError(
                    f"glTF buffer {i} declares {declared} bytes but only {avail} are present",
                    declared=declared,
                    available=avail,
                )
            sizes.append(declared)
        views = doc.get("bufferViews", [])
        view_len: list[int] = []
        for i, v in enumerate(views):
            b = _int(v.get("buffer", -1), f"bufferViews[{i}].buffer")
            if b >= len(sizes):
                raise CorruptMeshError(f"glTF bufferView {i} refers to a missing buffer {b}")
            off = _int(v.get("byteOffset", 0), f"bufferViews[{i}].byteOffset")
            n = _int(v.get("byteLength", 0), f"bufferViews[{i}].byteLength")
            if off + n > sizes[b]:
                raise CorruptMeshError(f"glTF bufferView {i} runs past the end of buffer {b}")
            view_len.append(n)
        accessors = doc.get("accessors", [])
        acc_count: list[int] = []
        unbacked = 0  # bytes of accessors a reader fills with zeros (no bufferView)
        for i, a in enumerate(accessors):
            count = _int(a.get("count", 0), f"accessors[{i}].count")
            comp = _GLTF_COMPONENT.get(a.get("componentType"))
            ncomp = _GLTF_TYPE.get(a.get("type"))
            if comp is None or ncomp is None:
                raise CorruptMeshError(f"glTF accessor {i} has an unknown component type")
            # Every declared count is untrusted, referenced or not, sparse or not: first against
            # the bytes that back it (a count the file cannot hold is a corrupt file), then
            # against the face limit (below).
            if "sparse" in a:
                _check_sparse(a["sparse"], i, count, comp * ncomp, views, view_len)
            if "bufferView" in a:
                vi = _int(a["bufferView"], f"accessors[{i}].bufferView")
                if vi >= len(view_len):
                    raise CorruptMeshError(f"glTF accessor {i} refers to a missing bufferView")
                stride = views[vi].get("byteStride") or comp * ncomp
                off = _int(a.get("byteOffset", 0), f"accessors[{i}].byteOffset")
                need = off + (count - 1) * stride + comp * ncomp if count else 0
                if need > view_len[vi]:
                    raise CorruptMeshError(
                        f"glTF accessor {i} declares {count} elements ({need} bytes) but its "
                        f"bufferView has {view_len[vi]}",
                        declared=count,
                    )
            else:  # zero-filled (then perhaps sparse-patched): allowed, but it is allocated
                unbacked += count * comp * ncomp
            acc_count.append(count)
        budget = UNBACKED_ACCESSOR_FACTOR * sum(sizes) + (1 << 20)
        if unbacked > budget:
            raise CorruptMeshError(
                f"glTF accessors without a bufferView declare {unbacked} bytes of zero-filled "
                f"data, more than {UNBACKED_ACCESSOR_FACTOR} x the {sum(sizes)} bytes of its "
                "buffers (plus 1 MiB): the counts do not describe this file",
                declared_bytes=unbacked,
                buffer_bytes=sum(sizes),
            )
        for i, count in enumerate(acc_count):
            _limit_vertices(count, max_faces, f"glTF accessor {i}")

        def tris(mesh_index: int) -> tuple[int, int]:
            meshes = doc.get("meshes", [])
            if not (0 <= mesh_index < len(meshes)):
                raise CorruptMeshError(f"glTF node refers to a missing mesh {mesh_index}")
            t = v = 0
            for prim in meshes[mesh_index].get("primitives", []):
                pos = prim.get("attributes", {}).get("POSITION")
                npos = acc_count[_int(pos, "POSITION")] if pos is not None else 0
                nidx = acc_count[_int(prim["indices"], "indices")] if "indices" in prim else npos
                mode = prim.get("mode", 4)
                t += nidx // 3 if mode == 4 else max(nidx - 2, 0) if mode in (5, 6) else 0
                v += npos
            return t, v

        nodes = doc.get("nodes", [])
        instanced = [n["mesh"] for n in nodes if isinstance(n, dict) and "mesh" in n]
        if not instanced:
            instanced = list(range(len(doc.get("meshes", []))))
        total_t = total_v = 0
        for m in instanced:
            t, v = tris(_int(m, "node.mesh"))
            total_t += t
            total_v += v
            _limit_faces(total_t, max_faces, "glTF accessors")
            _limit_vertices(total_v, max_faces, "glTF accessors")
    except (AttributeError, TypeError, KeyError, IndexError) as e:
        log.info("glTF check failed: %r", e)
        raise CorruptMeshError(
            "glTF document is malformed: an entry of its buffers, bufferViews, accessors, meshes "
            "or nodes is not shaped as glTF 2.0 describes it"
        ) from None


# ----------------------------------------------------------------------------------------------
# Parsing


_READERS = {
    "obj": readers.read_obj,
    "off": readers.read_off,
    "ply": readers.read_ply,
    "stl": readers.read_stl,
}


def parse(data: bytes, file_type: str, path: Path | None, name: str) -> RawMesh:
    """Parse checked bytes into a :class:`RawMesh` (scenes merged, node transforms applied).

    OBJ, OFF, PLY and STL are read by the strict readers of ``readers`` (errors name the line,
    element and index); GLB and glTF by trimesh, after ``check_header`` has checked every buffer,
    view and accessor against the real sizes. A parser's own exception text is logged, never
    returned: it speaks of the parser's arrays, not of the file.
    """
    reader = _READERS.get(file_type)
    if reader is not None:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            v, f = reader(data)
        vertices, faces = _checked_arrays(v, f)
        return RawMesh(vertices, faces, file_type, name)
    try:
        # Malformed input makes numpy warn inside the parsers; the checks below judge the result.
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            loaded = _trimesh_load(data, file_type, path)
    except MemoryError:
        raise
    except Exception as e:  # every parser failure is a corrupt file to the caller
        log.info("%s parser failed: %s: %s", file_type, type(e).__name__, e)
        raise CorruptMeshError(
            f"the {file_type.upper()} file could not be read: its JSON, buffers and accessors do "
            "not describe a triangle mesh"
        ) from None
    if not isinstance(loaded, trimesh.Trimesh):
        raise EmptyMeshError(f"the {file_type.upper()} file holds no triangle mesh")
    vertices, faces = _checked_arrays(loaded.vertices, loaded.faces)
    return RawMesh(vertices, faces, file_type, name)


def _trimesh_load(data: bytes, file_type: str, path: Path | None) -> Any:
    if file_type == "gltf" and path is not None:
        return trimesh.load(str(path), file_type="gltf", force="mesh", process=False)
    return trimesh.load(io.BytesIO(data), file_type=file_type, force="mesh", process=False)


def _checked_arrays(vertices: Any, faces: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(V, 3) float64`` and ``(F, 3) int64`` arrays, or :class:`CorruptMeshError`."""
    try:
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
    except (TypeError, ValueError, OverflowError):
        raise CorruptMeshError("vertex or face data is not numeric") from None
    if v.size == 0:
        v = v.reshape(0, 3)
    if f.size == 0:
        f = f.reshape(0, 3)
    if v.ndim != 2 or v.shape[1] != 3:
        raise CorruptMeshError(f"vertices must have 3 coordinates, got {v.shape[-1]}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise CorruptMeshError(f"faces must be triangles, got {f.shape[-1]} vertices per face")
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        bad = int(np.flatnonzero(((f < 0) | (f >= len(v))).any(axis=1))[0])
        raise FaceIndexError(
            f"face {bad + 1} refers to a vertex that does not exist (the mesh has {len(v)} "
            "vertices)",
            face=bad + 1,
            n_vertices=len(v),
        )
    return v, f


def from_trimesh(mesh: trimesh.Trimesh, name: str | None) -> RawMesh:
    """A :class:`RawMesh` copy of an in-memory ``trimesh.Trimesh``."""
    vertices, faces = _checked_arrays(mesh.vertices, mesh.faces)
    return RawMesh(vertices.copy(), faces.copy(), "trimesh", name or "object")


def embed_gltf(scene: trimesh.Scene) -> bytes:
    """A self-contained glTF (JSON with data-URI buffers) of ``scene``: handy for tests and clients."""
    files = scene.export(file_type="gltf")
    doc = json.loads(files["model.gltf"])
    for b in doc.get("buffers", []):
        uri = b.get("uri")
        if uri and not uri.startswith("data:"):
            b["uri"] = (
                "data:application/octet-stream;base64," + base64.b64encode(files[uri]).decode()
            )
    return json.dumps(doc).encode()
