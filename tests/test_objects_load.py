"""load_object: formats, every error path on a crafted bad mesh, units, canonical frame, samples."""

from __future__ import annotations

import io
import json
import struct
import tracemalloc

import numpy as np
import pytest
import trimesh

from forcegrasp.model.objects import (
    ALL_ERRORS,
    CorruptMeshError,
    EmptyMeshError,
    FaceIndexError,
    InvalidGravityError,
    MeshError,
    NonFiniteMeshError,
    TooManyFacesError,
    TruncatedMeshError,
    UngraspableSizeError,
    UnknownFormatError,
    ZeroAreaError,
    ZeroVolumeError,
    load_object,
)
from forcegrasp.model.objects.formats import embed_gltf
from forcegrasp.model.objects.primitives import make_shape
from forcegrasp.model.objects.sdf import exact_sdf

BOX = (0.10, 0.06, 0.04)  # metres


@pytest.fixture(scope="module")
def box() -> trimesh.Trimesh:
    return trimesh.creation.box(extents=BOX)


def _exports(mesh: trimesh.Trimesh) -> dict[str, bytes]:
    scene = trimesh.Scene([mesh])
    return {
        "obj": mesh.export(file_type="obj").encode(),
        "stl": mesh.export(file_type="stl"),
        "stl_ascii": mesh.export(file_type="stl_ascii").encode(),
        "ply": mesh.export(file_type="ply"),
        "off": mesh.export(file_type="off").encode(),
        "glb": scene.export(file_type="glb"),
        "gltf": embed_gltf(scene),
    }


@pytest.mark.parametrize("fmt", ["obj", "stl", "stl_ascii", "ply", "off", "glb", "gltf"])
def test_every_format_loads_the_same_box(box: trimesh.Trimesh, fmt: str) -> None:
    data = _exports(box)[fmt]
    obj = load_object(data)  # sniffed, no file_type
    assert obj.file_type == ("stl" if fmt == "stl_ascii" else fmt)
    assert np.allclose(sorted(obj.extents_m), sorted(BOX), atol=1e-6)
    assert obj.watertight
    assert obj.mass.volume_m3 == pytest.approx(np.prod(BOX), rel=1e-6)
    assert obj.units_detected == "m" and obj.scale_to_metres == 1.0


def test_path_bytes_fileobj_and_trimesh_sources_agree(tmp_path, box: trimesh.Trimesh) -> None:
    path = tmp_path / "box.stl"
    box.export(path)
    a = load_object(path)
    b = load_object(path.read_bytes(), file_type="stl")
    with open(path, "rb") as fh:
        c = load_object(fh)
    d = load_object(trimesh.load(path, process=False))
    assert a.name == "box" and c.name == "box"
    assert a.content_hash == b.content_hash == c.content_hash == d.content_hash
    assert np.array_equal(a.points, b.points) and np.array_equal(a.points, d.points)


def test_glb_scene_is_merged_with_node_transforms() -> None:
    a = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    s = trimesh.creation.icosphere(subdivisions=2, radius=0.02)
    scene = trimesh.Scene()
    scene.add_geometry(a)
    scene.add_geometry(s, transform=trimesh.transformations.translation_matrix((0.1, 0, 0)))
    obj = load_object(scene.export(file_type="glb"))
    # Box from -0.02 to 0.02, sphere from 0.08 to 0.12 along x: 14 cm in all.
    assert obj.extents_m.max() == pytest.approx(0.14, abs=1e-3)
    assert obj.repairs["components"] == 2
    assert obj.mass.volume_m3 == pytest.approx(a.volume + s.volume, rel=1e-6)


# --- error paths, one crafted bad mesh each -----------------------------------------------------


def _stl_header(n_faces: int, body: bytes = b"") -> bytes:
    return b"\0" * 80 + struct.pack("<I", n_faces) + body


def _glb_with(doc_edit, mesh: trimesh.Trimesh) -> bytes:
    glb = trimesh.Scene([mesh]).export(file_type="glb")
    jlen = struct.unpack_from("<I", glb, 12)[0]
    doc = json.loads(glb[20 : 20 + jlen])
    doc_edit(doc)
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    rest = glb[20 + jlen :]
    out = glb[:12] + struct.pack("<II", len(js), 0x4E4F534A) + js + rest
    return out[:8] + struct.pack("<I", len(out)) + out[12:]


def _bad_cases(box: trimesh.Trimesh) -> list[tuple[str, dict, type[MeshError]]]:
    flat = trimesh.Trimesh(
        [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]], [[0, 1, 2], [1, 3, 2]], process=False
    )
    collinear = trimesh.Trimesh([[0, 0, 0], [0.05, 0, 0], [0.1, 0, 0]], [[0, 1, 2]], process=False)
    big_accessor = _glb_with(lambda d: d["accessors"][0].update(count=10**9), box)
    big_buffer = _glb_with(lambda d: d["buffers"][0].update(byteLength=2**33), box)
    nan_obj = b"v 0 0 0\nv nan 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 2 3\nf 1 3 4\n"
    ply_huge = (
        b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
        b"property float y\nproperty float z\nelement face 1000000000\n"
        b"property list uchar int vertex_indices\nend_header\n" + b"\0" * 36
    )
    ply_truncated = ply_huge.replace(b"1000000000", b"1000")
    return [
        ("garbage bytes", {"source": b"this is not a mesh, just words"}, UnknownFormatError),
        ("unsupported type", {"source": b"x", "file_type": "fbx"}, UnknownFormatError),
        (
            "stl truncated",
            {"source": _stl_header(1000, b"\0" * 100), "file_type": "stl"},
            TruncatedMeshError,
        ),
        ("ply truncated", {"source": ply_truncated}, TruncatedMeshError),
        (
            "obj face index 0",
            {"source": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "file_type": "obj"},
            FaceIndexError,
        ),
        ("glb bad magic", {"source": b"glTF" + b"\xff" * 40, "file_type": "glb"}, CorruptMeshError),
        ("gltf not json", {"source": b"{ not json", "file_type": "gltf"}, CorruptMeshError),
        ("glb accessor past its view", {"source": big_accessor}, CorruptMeshError),
        ("empty file", {"source": b"   \n", "file_type": "obj"}, EmptyMeshError),
        ("vertices only", {"source": b"v 0 0 0\nv 1 0 0\nv 0 1 0\n"}, EmptyMeshError),
        ("nan vertex", {"source": nan_obj, "file_type": "obj"}, NonFiniteMeshError),
        ("collinear", {"source": collinear}, ZeroAreaError),
        (
            "coincident",
            {"source": trimesh.Trimesh([[0, 0, 0]] * 3, [[0, 1, 2]], process=False)},
            ZeroAreaError,
        ),
        ("flat", {"source": flat}, ZeroVolumeError),
        (
            "stl claims 1e9 in 134 bytes: not an STL, not a large one",
            {"source": _stl_header(10**9, b"\0" * 50), "file_type": "stl"},
            CorruptMeshError,
        ),
        ("ply claims 1e9", {"source": ply_huge}, TooManyFacesError),
        ("off claims 2e9", {"source": b"OFF\n3 2000000000 0\n0 0 0\n"}, TooManyFacesError),
        ("glb claims 8 GiB", {"source": big_buffer}, CorruptMeshError),
        ("over limit", {"source": box, "max_faces": 10}, TooManyFacesError),
        ("too small", {"source": trimesh.creation.box(extents=(0.005,) * 3)}, UngraspableSizeError),
        (
            "too large",
            {"source": trimesh.creation.box(extents=(1.2, 0.3, 0.3))},
            UngraspableSizeError,
        ),
        ("zero gravity", {"source": box, "gravity": (0, 0, 0)}, InvalidGravityError),
        ("nan gravity", {"source": box, "gravity": (0, np.nan, 1)}, InvalidGravityError),
    ]


def test_every_error_path_raises_its_own_error(box: trimesh.Trimesh) -> None:
    seen = set()
    for label, kwargs, err in _bad_cases(box):
        with pytest.raises(err) as info:
            load_object(**kwargs)
        e = info.value
        assert isinstance(e, ValueError), label
        assert type(e) is err, (label, type(e))
        assert e.code == err.code and e.as_dict()["code"] == err.code, label
        assert str(e), label
        seen.add(err)
    assert seen == set(ALL_ERRORS)
    assert len({e.code for e in ALL_ERRORS}) == len(ALL_ERRORS)  # stable, distinct codes


def test_claimed_huge_counts_fail_fast_with_bounded_memory(box: trimesh.Trimesh) -> None:
    cases = [
        (_stl_header(4_000_000_000, b"\0" * 50), "stl"),
        (b"OFF\n3 2000000000 0\n", "off"),
        (_glb_with(lambda d: d["accessors"][0].update(count=2_000_000_000), box), "glb"),
    ]
    for data, ft in cases:
        tracemalloc.start()
        with pytest.raises((TooManyFacesError, CorruptMeshError)):
            load_object(data, file_type=ft)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert peak < 2_000_000, peak  # nothing near the claimed size was allocated


def test_file_larger_than_the_face_limit_allows_is_refused_unread(tmp_path) -> None:
    path = tmp_path / "huge.obj"
    with open(path, "wb") as fh:
        fh.truncate(50_000_000)  # sparse file: 50 MB of zeros
    with pytest.raises(TooManyFacesError):
        load_object(path, max_faces=1000)


def test_missing_path_is_file_not_found(tmp_path) -> None:
    with pytest.raises(FileNotFoundError):
        load_object(tmp_path / "nope.stl")


# --- units --------------------------------------------------------------------------------------


def test_millimetre_mesh_is_detected_and_reported(box: trimesh.Trimesh) -> None:
    mm = box.copy()
    mm.apply_scale(1000.0)
    obj = load_object(mm.export(file_type="stl"), file_type="stl")
    assert obj.units_detected == "mm" and obj.scale_to_metres == pytest.approx(1e-3)
    assert np.allclose(sorted(obj.extents_m), sorted(BOX), atol=1e-6)
    # to_caller gives back the caller's millimetres.
    back = obj.to_caller(obj.mesh.vertices)
    assert np.allclose(np.sort(np.ptp(back, axis=0)), np.sort(np.asarray(BOX) * 1000), atol=1e-3)
    # A metre mesh stays in metres; forcing units overrides the guess, and a wrong force errors
    # with a hint.
    assert load_object(box).units_detected == "m"
    assert load_object(mm, units="mm").units_detected == "mm"
    with pytest.raises(UngraspableSizeError, match="units='mm'"):
        load_object(mm, units="m")
    with pytest.raises(UngraspableSizeError, match="units='m'"):
        load_object(box, units="mm")
    with pytest.raises(ValueError):
        load_object(box, units="inch")


# --- canonical frame ----------------------------------------------------------------------------


def _lopsided() -> trimesh.Trimesh:
    """A box with a small box on one corner: CoM off the bounding-box centre, known exactly."""
    a = trimesh.creation.box(extents=(0.08, 0.06, 0.04))
    b = trimesh.creation.box(extents=(0.02, 0.02, 0.02))
    b.apply_translation((0.05, 0.02, 0.01))
    m = trimesh.boolean.union([a, b], engine="manifold")
    m.apply_translation((0.3, -0.2, 0.1))  # caller frame far from the origin
    return m


@pytest.mark.parametrize("gravity", [(0, 0, -1), (0, 0, 1), (1, 0, 0), (0.3, -0.5, 0.2)])
def test_canonical_frame_com_origin_gravity_down_round_trip(gravity) -> None:
    m = _lopsided()
    obj = load_object(m, gravity=gravity)
    # Centre of mass at the origin of the canonical frame.
    assert np.allclose(obj.mesh.center_mass, 0.0, atol=1e-9)
    assert np.allclose(obj.to_input[:3, 3], m.center_mass, atol=1e-9)
    assert obj.mass.method == "volume"
    # Gravity (caller frame) maps to -z; the rotation is proper.
    r_in = obj.to_input[:3, :3]
    g = np.asarray(gravity, float) / np.linalg.norm(gravity)
    assert np.allclose(r_in.T @ g, (0, 0, -1), atol=1e-12)
    assert np.allclose(r_in @ r_in.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r_in) == pytest.approx(1.0)
    # to_input maps the canonical mesh back onto the caller's (same vertex order).
    assert np.allclose(obj.to_caller(obj.mesh.vertices), m.vertices, atol=1e-9)
    # Inertia rotates with the frame: principal moments are frame-independent.
    ref = m.moment_inertia / m.mass
    assert np.allclose(obj.mass.principal_inertia_kgm2, np.linalg.eigvalsh(ref), rtol=1e-6)


def test_gravity_rotation_is_the_smallest_one() -> None:
    obj = load_object(_lopsided(), gravity=(0, 0, -1))
    assert np.allclose(obj.to_input[:3, :3], np.eye(3))  # already down: no rotation
    g = np.array([1.0, 0.0, -1.0]) / np.sqrt(2)
    r = load_object(_lopsided(), gravity=g).to_input[:3, :3].T
    angle = np.degrees(np.arccos((np.trace(r) - 1) / 2))
    assert angle == pytest.approx(45.0)  # exactly the angle between g and -z


# --- samples ------------------------------------------------------------------------------------


def test_samples_are_seeded_on_the_surface_with_outward_normals() -> None:
    m = make_shape("superquadric", 4)
    a = load_object(m, seed=3)
    b = load_object(m, seed=3)
    c = load_object(m, seed=4)
    assert a.points.shape == (2048, 3) and a.points.dtype == np.float32
    assert a.normals.shape == (2048, 3) and a.normals.dtype == np.float32
    assert np.array_equal(a.points, b.points) and np.array_equal(a.normals, b.normals)
    assert not np.allclose(a.points, c.points)
    assert np.allclose(np.linalg.norm(a.normals, axis=1), 1.0, atol=1e-5)
    assert np.abs(exact_sdf(a, a.points)).max() < 1e-6  # on the surface
    out = exact_sdf(a, a.points + 2e-3 * a.normals)
    inside = exact_sdf(a, a.points - 2e-3 * a.normals)
    assert (out > 0).mean() > 0.99 and (inside < 0).mean() > 0.99
    assert load_object(m, n_samples=100).points.shape == (100, 3)


def test_samples_are_area_weighted() -> None:
    # A 10 x 10 x 1 cm slab: the two big faces hold 200 / 240 of the area.
    obj = load_object(trimesh.creation.box(extents=(0.1, 0.1, 0.01)), n_samples=20000, seed=1)
    on_big = np.abs(np.abs(obj.points[:, 2]) - 0.005) < 1e-7
    assert on_big.mean() == pytest.approx(200 / 240, abs=0.01)


def test_summary_is_json_ready(box: trimesh.Trimesh) -> None:
    s = load_object(box, name="b").summary()
    text = json.dumps(s)
    assert json.loads(text)["name"] == "b" and s["watertight"] is True
    assert s["mass"]["mass_kg"] == 1.0


def test_file_like_text_and_str_content_are_rejected_clearly(box: trimesh.Trimesh) -> None:
    with pytest.raises(TypeError, match="bytes"):
        load_object(box.export(file_type="obj"))  # a str of file content, not a path
    assert load_object(io.BytesIO(box.export(file_type="stl")), file_type="stl").watertight


def test_mutated_files_raise_only_mesh_errors() -> None:
    # A small seeded fuzz: flipped bytes, truncation, inserted junk and overwritten digits in
    # every format. Each attempt must load or raise a MeshError (a 4xx for the service), never
    # anything else.
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.05)
    files = _exports(mesh)
    files["ply_ascii"] = mesh.export(file_type="ply", encoding="ascii")
    rng = np.random.default_rng(0)
    outcomes = set()
    for data in files.values():
        for _ in range(25):
            b = bytearray(data)
            op = rng.integers(4)
            j = int(rng.integers(len(b)))
            if op == 0:
                for k in rng.integers(0, len(b), 5):
                    b[k] = int(rng.integers(256))
            elif op == 1:
                b = b[:j]
            elif op == 2:
                b[j:j] = rng.integers(0, 256, 20).astype(np.uint8).tobytes()
            else:
                b[j : j + 8] = b"99999999"
            try:
                load_object(bytes(b), n_samples=16)
                outcomes.add("ok")
            except MeshError as e:
                outcomes.add(e.code)
    assert "ok" in outcomes and "corrupt_mesh" in outcomes


def test_gltf_path_with_external_buffer(tmp_path, box: trimesh.Trimesh) -> None:
    files = trimesh.Scene([box]).export(file_type="gltf")
    for fname, blob in files.items():
        (tmp_path / fname).write_bytes(blob)
    obj = load_object(tmp_path / "model.gltf")
    assert np.allclose(sorted(obj.extents_m), sorted(BOX), atol=1e-6)
    # The same document as bytes cannot reach its external buffer: refused, not fetched.
    with pytest.raises(CorruptMeshError, match="not available"):
        load_object(files["model.gltf"], file_type="gltf")
