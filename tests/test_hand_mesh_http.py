"""Hand meshes over HTTP against a real server: ``params.return_mesh`` and ``GET /v1/hand``.

The vertices come back in the frame and units of the grasp's joints (the caller's axes, metres):
the five fingertip joints are fingertip vertices, so they must coincide exactly, also for a
millimetre mesh that was moved and turned. Then the SDK's ``hand_mesh`` / ``save_ply`` (no numpy)
and the stdlib mesh reader and codec.
"""

from __future__ import annotations

import base64
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
import trimesh
from test_service_harness import Server

from forcegrasp import api, encoding, meshfiles
from forcegrasp.client import Client

ENV = {"FORCEGRASP_METHODS": "heuristic-wrap"}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    s = Server(tmp_path_factory.mktemp("mesh"), workers=0, env=ENV)
    s.wait_ready()
    yield s
    s.stop()


def _cylinder() -> trimesh.Trimesh:
    return trimesh.creation.cylinder(radius=0.035, height=0.12, sections=24)


def _post(server: Server, stl: bytes, **params: object) -> dict:
    body = {"n": 2, "method": "heuristic-wrap", "seed": 1, **params}
    r = httpx.post(
        server.url + "/v1/grasps",
        files={"mesh": ("m.stl", stl)},
        data={"params": __import__("json").dumps(body)},
        timeout=120,
    )
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


def test_hand_route_and_return_mesh_in_the_joints_frame(server: Server) -> None:
    r = httpx.get(server.url + "/v1/hand", timeout=30)
    assert r.status_code == 200, r.text
    hand = r.json()
    faces = np.frombuffer(base64.b64decode(hand["faces"]), dtype="<i4").reshape(hand["faces_shape"])
    parts = np.frombuffer(base64.b64decode(hand["parts"]), dtype=np.uint8)
    v = hand["num_vertices"]
    assert hand["model"] == "anny-open-right" and faces.shape == (hand["num_faces"], 3)
    assert faces.min() == 0 and faces.max() == v - 1 and parts.shape == (v,)
    assert set(np.unique(parts)) == set(range(16)) and len(hand["part_names"]) == 16
    assert len(hand["joint_names"]) == 21 and hand["part_names"][0] == "palm"
    # revalidation: the same ETag gives 304 and no body
    tag = r.headers["etag"]
    r2 = httpx.get(server.url + "/v1/hand", headers={"If-None-Match": tag}, timeout=30)
    assert r2.status_code == 304 and r2.content == b""

    plain = _post(server, bytes(_cylinder().export(file_type="stl")))
    assert plain["grasps"][0]["mesh"] is None and plain["hand_model"] == "anny-open-right"

    # a millimetre mesh, turned and moved: vertices still in the joints' frame, metres
    t = trimesh.transformations.rotation_matrix(0.7, [1.0, 0.2, 0.4])
    t[:3, 3] = [0.3, -0.2, 0.5]
    mm = _cylinder().apply_transform(t).apply_scale(1000.0)
    res = _post(server, bytes(mm.export(file_type="stl")), return_mesh=True)
    assert res["object"]["scale_applied"] == pytest.approx(0.001)
    for g in res["grasps"]:
        m = g["mesh"]
        assert m["shape"] == [v, 3] and m["dtype"] == "float32" and m["units"] == "m"
        verts = np.frombuffer(base64.b64decode(m["vertices"]), dtype="<f4").reshape(v, 3)
        joints = np.asarray(g["joints"])
        np.testing.assert_allclose(verts[hand["tip_vertex_ids"]], joints[16:], atol=2e-6)
        # metres, around the moved object: the hand is within 25 cm of the object's centre
        centre = np.asarray(mm.bounding_box.centroid) * 1e-3
        assert np.linalg.norm(verts.mean(0) - centre) < 0.25
        # the mesh is about 1/3 of the JSON list of floats it replaces
        assert len(m["vertices"]) < 0.5 * len(str(verts.tolist()))


def test_sdk_hand_mesh_and_ply_with_the_object(server: Server, tmp_path: Path) -> None:
    obj = _cylinder()
    path = tmp_path / "cyl_mm.stl"
    obj.copy().apply_scale(1000.0).export(path)
    with Client(server.url, timeout_s=120) as fg:
        res = fg.generate(path, n=1, method="heuristic-wrap", return_mesh=True)
        g = res.grasps[0]
        verts, faces = g.hand_mesh()
        hand = fg.hand()
        assert len(verts) == hand.num_vertices and len(faces) == hand.num_faces
        out = g.save_ply(tmp_path / "g.ply", object=path)
        without = fg.generate(path, n=1, method="heuristic-wrap")
        with pytest.raises(ValueError, match="return_mesh=True"):
            without.grasps[0].hand_mesh()
    m = trimesh.load(out, process=False)
    nv, nf = hand.num_vertices, hand.num_faces
    assert len(m.vertices) == nv + len(obj.vertices) and len(m.faces) == nf + len(obj.faces)
    # the object part is back in metres (STL corners welded): the same solid as the metre mesh
    part = trimesh.Trimesh(m.vertices[nv:], m.faces[nf:] - nv, process=False)
    np.testing.assert_allclose(part.bounds, obj.bounds, atol=1e-6)
    assert part.is_watertight and part.volume == pytest.approx(obj.volume, rel=1e-5)
    np.testing.assert_allclose(m.vertices[:nv], np.asarray(verts), atol=1e-7)
    np.testing.assert_array_equal(m.faces[:nf], np.asarray(faces))

    # a response read back from JSON: faces passed in (or use_hand), the scale travels with it
    again = api.GenerateResponse.model_validate_json(res.model_dump_json())
    with pytest.raises(ValueError, match="no hand faces"):
        again.grasps[0].hand_mesh()
    assert again.grasps[0].hand_mesh(hand)[0] == verts
    wrong = hand.model_copy(update={"model": "mano"})
    with pytest.raises(ValueError, match="not this grasp"):
        again.grasps[0].hand_mesh(wrong)


@pytest.mark.parametrize("fmt", ["stl", "obj", "off", "ply"])
def test_stdlib_mesh_reader_agrees_with_trimesh(fmt: str, tmp_path: Path) -> None:
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    data = m.export(file_type=fmt)
    raw = data.encode() if isinstance(data, str) else bytes(data)
    verts, faces = meshfiles.read_mesh(raw, fmt)
    got = trimesh.Trimesh(np.asarray(verts), np.asarray(faces), process=False)
    assert len(faces) == len(m.faces)
    assert got.volume == pytest.approx(m.volume, rel=1e-5)
    assert got.is_watertight
    if fmt == "stl":  # ASCII STL too
        text = trimesh.exchange.stl.export_stl_ascii(m).encode()
        v2, f2 = meshfiles.read_mesh(text, "stl")
        assert len(f2) == len(m.faces) and len(v2) == len(m.vertices)
    with pytest.raises(meshfiles.MeshFileError):
        meshfiles.read_mesh(b"junk", fmt)


def test_codec_round_trip_and_size_checks() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(7, 3)).astype("<f4")
    text = encoding.encode(a.ravel().tolist(), "float32")
    assert text == base64.b64encode(a.tobytes()).decode()
    back = encoding.decode(text, "float32", [7, 3])
    np.testing.assert_array_equal(np.asarray(back, dtype=np.float32).reshape(7, 3), a)
    with pytest.raises(encoding.EncodingError, match="bytes"):
        encoding.decode(text, "float32", [8, 3])
    with pytest.raises(encoding.EncodingError, match="base64"):
        encoding.decode("***", "float32", [1])
    with pytest.raises(encoding.EncodingError, match="dtype"):
        encoding.decode(text, "float64", [7, 3])
