"""Untrusted input, class by class: declared counts, truncation, indices, foreign bytes, tiny meshes.

Each case asserts the error class (so the code and the HTTP status), bounded memory where memory is
the risk, and a message in the file's own terms with no text of a parser library in it. The same
files are posted to a real server in ``test_service_bad_input.py``.
"""

from __future__ import annotations

import json
import re
import struct
import tracemalloc

import numpy as np
import pytest
import trimesh

from forcegrasp.model.objects import (
    CorruptMeshError,
    FaceIndexError,
    MeshError,
    TruncatedMeshError,
    UngraspableSizeError,
    UnknownFormatError,
    load_object,
)
from forcegrasp.model.objects.formats import embed_gltf

# Phrases of numpy, trimesh and json exceptions seen in messages before (issue 13), and others of
# the same kind: none may reach a user.
RAW_LIBRARY_TEXT = re.compile(
    r"operands could not be broadcast|is out of bounds for axis|inhomogeneous|"
    r"setting an array element|could not be read to its end|unexpected length|"
    r"Traceback|Error\(|Expecting|char \d+|dtype|ndarray|numpy|trimesh",
    re.IGNORECASE,
)


def sphere() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=3, radius=0.05)


def exports(mesh: trimesh.Trimesh) -> dict[str, tuple[bytes, str]]:
    scene = trimesh.Scene([mesh])
    return {
        "obj": (mesh.export(file_type="obj").encode(), "obj"),
        "off": (mesh.export(file_type="off").encode(), "off"),
        "ply_binary": (mesh.export(file_type="ply"), "ply"),
        "ply_ascii": (mesh.export(file_type="ply", encoding="ascii"), "ply"),
        "stl_binary": (mesh.export(file_type="stl"), "stl"),
        "stl_ascii": (mesh.export(file_type="stl_ascii").encode(), "stl"),
        "glb": (scene.export(file_type="glb"), "glb"),
        "gltf": (embed_gltf(scene), "gltf"),
    }


def glb_edited(edit) -> bytes:  # type: ignore[no-untyped-def]
    """A 0.1 m box as GLB, with its JSON chunk changed by ``edit(doc)``."""
    glb = trimesh.Scene([trimesh.creation.box(extents=(0.1, 0.1, 0.1))]).export(file_type="glb")
    jlen = struct.unpack_from("<I", glb, 12)[0]
    doc = json.loads(glb[20 : 20 + jlen])
    edit(doc)
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    out = glb[:12] + struct.pack("<II", len(js), 0x4E4F534A) + js + glb[20 + jlen :]
    return out[:8] + struct.pack("<I", len(out)) + out[12:]


def sparse_normal(count: int):  # type: ignore[no-untyped-def]
    """The issue's file: a NORMAL accessor of ``count`` elements, sparse with 0 values."""

    def edit(doc: dict) -> None:
        doc["accessors"].append(
            {"componentType": 5126, "type": "VEC3", "count": count, "sparse": {"count": 0}}
        )
        doc["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = len(doc["accessors"]) - 1

    return edit


def unreferenced(count: int):  # type: ignore[no-untyped-def]
    def edit(doc: dict) -> None:
        doc["accessors"].append({"componentType": 5126, "type": "VEC3", "count": count})

    return edit


def sparse_with_views(count: int):  # type: ignore[no-untyped-def]
    """A sparse accessor whose index and value views exist but hold far fewer than ``count``."""

    def edit(doc: dict) -> None:
        doc["accessors"].append(
            {
                "componentType": 5126,
                "type": "VEC3",
                "count": count,
                "sparse": {
                    "count": count,
                    "indices": {"bufferView": 0, "componentType": 5125},
                    "values": {"bufferView": 0},
                },
            }
        )

    return edit


# Files made from a 1280-face sphere, cut at 50 % (plus a few bytes, to land inside a record) and
# at 80 %: each format's own truncation.
CUTS = [0.5, 0.8]


def bad_files() -> list[tuple[str, bytes, str, type[MeshError]]]:
    """(label, bytes, declared file type, expected error) for every class of the issue."""
    out: list[tuple[str, bytes, str, type[MeshError]]] = []
    for name, (data, ft) in exports(sphere()).items():
        for cut in CUTS:
            out.append((f"{name} cut at {cut:.0%}", data[: int(len(data) * cut) + 7], ft,
                        TruncatedMeshError))  # fmt: skip
    tet = b"v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n"
    out += [
        ("obj index 0", tet + b"f 0 1 2\n", "obj", FaceIndexError),
        ("obj index past the end", tet + b"f 1 2 3\nf 1 2 8\n", "obj", FaceIndexError),
        ("obj negative index before the first", tet + b"f -1 -2 -9\n", "obj", FaceIndexError),
        (
            "off index past the end",
            b"OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 4\n",
            "off",
            FaceIndexError,
        ),  # fmt: skip
        (
            "ply index past the end",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            b"property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
            b"end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n",
            "ply",
            FaceIndexError,
        ),
        ("glb sparse accessor 5e7", glb_edited(sparse_normal(50_000_000)), "glb", CorruptMeshError),
        (
            "glb sparse accessor 1e8",
            glb_edited(sparse_normal(100_000_000)),
            "glb",
            CorruptMeshError,
        ),
        (
            "glb unreferenced accessor 1e8",
            glb_edited(unreferenced(100_000_000)),
            "glb",
            CorruptMeshError,
        ),  # fmt: skip
        (
            "glb sparse views too short",
            glb_edited(sparse_with_views(10_000_000)),
            "glb",
            CorruptMeshError,
        ),  # fmt: skip
        (
            "random bytes named .stl",
            np.random.default_rng(0).integers(0, 256, 5000).astype(np.uint8).tobytes(),
            "stl",
            CorruptMeshError,
        ),
        (
            "png named .stl",
            b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR" + b"\0" * 500,
            "stl",
            UnknownFormatError,
        ),
    ]
    return out


CASES = bad_files()


@pytest.mark.parametrize("label,data,ft,err", CASES, ids=[c[0] for c in CASES])
def test_bad_file_is_refused_with_its_code_in_the_files_terms(
    label: str, data: bytes, ft: str, err: type[MeshError]
) -> None:
    tracemalloc.start()
    try:
        with pytest.raises(MeshError) as info:
            load_object(data, file_type=ft, n_samples=16)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    e = info.value
    assert type(e) is err, (label, type(e), str(e))
    assert e.code == err.code and e.http_status in (400, 422)
    assert not RAW_LIBRARY_TEXT.search(str(e)), str(e)
    # The huge declared counts are refused before anything near their size is allocated (the
    # 1280-face files themselves take well under 5 MB to parse).
    assert peak < 5_000_000, (label, peak)


def test_messages_name_the_line_and_the_index_as_written() -> None:
    tet = b"v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n"
    with pytest.raises(
        FaceIndexError, match=r"line 6: face index 8 .* 4 vertices, numbered from 1"
    ):
        load_object(tet + b"f 1 2 3\nf 1 2 8\n", file_type="obj")
    with pytest.raises(FaceIndexError, match=r"line 5: face index 0 .*from 1"):
        load_object(tet + b"f 0 1 2\n", file_type="obj")
    off = b"OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 4\n"
    with pytest.raises(FaceIndexError, match=r"OFF line 7: face 1 refers to vertex 4,.*from 0"):
        load_object(off, file_type="off")
    data, _ = exports(sphere())["off"]
    cut = data[: int(len(data) * 0.8)]
    with pytest.raises(TruncatedMeshError, match=r"OFF line \d+: face \d+"):
        load_object(cut, file_type="off")
    stl, _ = exports(sphere())["stl_binary"]
    with pytest.raises(TruncatedMeshError, match=r"declares 1280 triangles .* cut short"):
        load_object(stl[:-30], file_type="stl")


def test_a_cut_at_a_line_end_is_reported_as_unreferenced_vertices() -> None:
    # An OBJ cut exactly after a whole face line cannot be told from a smaller file, but the
    # vertices no face uses any more are counted in the repairs beside watertight.
    data, _ = exports(sphere())["obj"]
    lines = data.decode().splitlines(keepends=True)
    faces = [i for i, ln in enumerate(lines) if ln.startswith("f ")]
    cut = "".join(lines[: faces[len(faces) // 2]]).encode()
    obj = load_object(cut, file_type="obj")
    assert obj.repairs["unreferenced_vertices"] > 0
    assert obj.watertight is False
    assert load_object(data, file_type="obj").repairs["unreferenced_vertices"] == 0


def test_negative_obj_indices_within_range_load() -> None:
    tet = b"v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n"
    faces = b"f -4 -2 -3\nf -4 -3 -1\nf -4 -1 -2\nf -3 -2 -1\n"
    obj = load_object(tet + faces, file_type="obj")
    assert obj.watertight and len(obj.mesh.faces) == 4


def test_polygons_are_fanned_in_obj_off_and_ply() -> None:
    box = trimesh.creation.box(extents=(0.1, 0.06, 0.04))
    v = box.vertices
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    off = "OFF\n8 6 0\n" + "".join(f"{a} {b} {c}\n" for a, b, c in v)
    off += "".join("4 " + " ".join(map(str, q)) + "\n" for q in quads)
    obj = "".join(f"v {a} {b} {c}\n" for a, b, c in v)
    obj += "".join("f " + " ".join(str(i + 1) for i in q) + "\n" for q in quads)
    for data, ft in ((off.encode(), "off"), (obj.encode(), "obj")):
        o = load_object(data, file_type=ft)
        assert len(o.mesh.faces) == 12 and o.watertight, ft
        assert o.mass.volume_m3 == pytest.approx(0.1 * 0.06 * 0.04, rel=1e-6)


def test_a_tiny_mesh_is_refused_with_a_number_that_shows_its_size() -> None:
    m = sphere()
    with pytest.raises(UngraspableSizeError) as info:
        load_object(trimesh.Trimesh(m.vertices * 1e-6, m.faces))
    msg = str(info.value)
    assert "0.00 cm" not in msg
    assert re.search(r"largest dimension 1e-05 cm", msg), msg  # 0.1 m x 1e-6 = 1e-7 m
