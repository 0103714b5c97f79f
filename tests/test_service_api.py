"""The web layer on a real server (``forcegrasp serve`` on loopback): routes, the error shape,
bad parameters, malformed meshes (each a 4xx with its code, in bounded time and memory), the
upload limit while streaming, API keys, and the job routes' 404/409/429."""

from __future__ import annotations

import base64
import json
import math
import select
import socket
import struct
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from test_service_harness import Server, assert_error_shape, box_stl, cylinder_obj, mesh_files

ZERO_HAND = {"global_orient": [0.0] * 3, "hand_pose": [0.0] * 45, "transl": [0.0, 0.0, 0.2]}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    # No workers: jobs stay queued, which is what the queue-limit test needs.
    s = Server(tmp_path_factory.mktemp("svc"), workers=0, env={"FORCEGRASP_QUEUE_MAX": "2"})
    s.wait_ready()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def http(server: Server) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=server.url, timeout=60) as c:
        yield c


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS")


def labels_params(**kw: object) -> str:
    return json.dumps({"hands": [ZERO_HAND], **kw})


# ------------------------------------------------------------------------------------ basics


def test_health_and_ready(http: httpx.Client) -> None:
    r = http.get("/v1/health")
    assert r.status_code == 200 and r.json()["status"] == "ok"
    # This server runs the default methods (FORCEGRASP_METHODS=all): the generator methods, the
    # physics synthesizer and the reference grasps all load, so it is ready.
    r = http.get("/v1/ready")
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["ready"] is True and body["checks"]["queue"] is True
    assert {"physics", "palm-under", "heuristic-wrap"} <= set(body["methods"])
    assert body["default_method"] == "force-aware" and "force-aware" in body["methods"]
    assert all(v == "loaded" for v in body["methods"].values()), body["methods"]
    assert body["checks"]["scores"] is True and body["checks"]["labels"] is True


def test_openapi_describes_both_body_kinds(http: httpx.Client) -> None:
    spec = http.get("/openapi.json").json()
    content = spec["paths"]["/v1/grasps"]["post"]["requestBody"]["content"]
    assert set(content) == {"application/json", "multipart/form-data"}
    assert "GenerateRequest" in spec["components"]["schemas"]
    assert {"/v1/health", "/v1/ready", "/v1/labels", "/v1/stability", "/v1/jobs/{job_id}"} <= set(
        spec["paths"]
    )


def test_unknown_route_and_method_are_json(http: httpx.Client) -> None:
    assert_error_shape(http.get("/v1/nope"), 404, "not_found")
    assert_error_shape(http.put("/v1/health"), 405, "method_not_allowed")


# --------------------------------------------------------------------------------- bad params


@pytest.mark.parametrize(
    ("params", "status", "code"),
    [
        ('{"n": 0}', 422, "invalid_params"),
        ('{"n": 65}', 422, "invalid_params"),
        ('{"gravity": [0, 0, 0]}', 422, "invalid_params"),
        ('{"gravity": [NaN, 0, -1]}', 422, "invalid_params"),
        ('{"gravity": [0, -1]}', 422, "invalid_params"),
        ('{"units": "inch"}', 422, "invalid_params"),
        ('{"nn": 3}', 422, "invalid_params"),
        ('{"seed": -1}', 422, "invalid_params"),
        ("{not json", 400, "bad_json"),
        ("[1, 2]", 400, "bad_json"),
    ],
)
def test_bad_generate_params(http: httpx.Client, params: str, status: int, code: str) -> None:
    r = http.post("/v1/grasps", **mesh_files(box_stl(), params=params))
    body = assert_error_shape(r, status, code)
    if code == "invalid_params":
        assert body["details"] and body["details"][0]["loc"]


def test_bad_bodies(http: httpx.Client) -> None:
    assert_error_shape(
        http.post("/v1/grasps", files={"other": ("x.stl", b"abc")}), 400, "mesh_missing"
    )
    assert_error_shape(
        http.post("/v1/grasps", content=b"mesh", headers={"content-type": "text/plain"}),
        415,
        "unsupported_media_type",
    )
    assert_error_shape(
        http.post("/v1/grasps", content=b"{", headers={"content-type": "application/json"}),
        400,
        "bad_json",
    )
    r = http.post("/v1/grasps", json={"mesh": {"format": "stl", "data_base64": "@@not base64@@"}})
    assert_error_shape(r, 400, "bad_base64")
    r = http.post("/v1/grasps", json={"mesh": {"format": "dwg", "data_base64": "AAAA"}})
    assert_error_shape(r, 422, "invalid_params")
    r = http.post("/v1/labels", **mesh_files(box_stl(), name="box.dwg", params=labels_params()))
    assert_error_shape(r, 400, "unknown_format")
    r = http.post("/v1/labels", **mesh_files(box_stl(), name="box", params=labels_params()))
    assert_error_shape(r, 400, "unknown_format")
    bad_hand = {**ZERO_HAND, "hand_pose": [0.0] * 44}
    r = http.post("/v1/labels", **mesh_files(box_stl(), params=json.dumps({"hands": [bad_hand]})))
    assert_error_shape(r, 422, "invalid_params")
    r = http.post("/v1/labels", **mesh_files(box_stl(), params=json.dumps({"hands": []})))
    assert_error_shape(r, 422, "invalid_params")


# ----------------------------------------------------------------------------- malformed meshes


def _stl_header(n_faces: int) -> bytes:
    return b"\0" * 80 + struct.pack("<I", n_faces)


def _stl_faces(n: int, rng: np.random.Generator) -> bytes:
    rec = np.zeros(n, dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = rng.uniform(-0.05, 0.05, (n, 3, 3))
    return rec.tobytes()


def _glb_gigabytes() -> bytes:
    # glTF binary header: magic, version 2, total length ~4 GB; a JSON chunk that claims 3.9 GB.
    return (
        b"glTF"
        + struct.pack("<II", 2, 0xFFFFFFF0)
        + struct.pack("<I", 0xF0000000)
        + b"JSON"
        + b"{}"
    )


def _ply_huge() -> bytes:
    return (
        b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\n"
        b"property float x\nproperty float y\nproperty float z\nelement face 4000000000\n"
        b"property list uchar int vertex_indices\nend_header\n" + b"\0" * 64
    )


def _malformed() -> list[tuple[str, str, bytes]]:
    rng = np.random.default_rng(0)
    return [
        ("truncated_stl", "t.stl", _stl_header(1000) + _stl_faces(10, rng)),
        ("garbage_stl", "g.stl", rng.bytes(5000)),
        ("garbage_glb", "g.glb", rng.bytes(5000)),
        ("garbage_ply", "g.ply", rng.bytes(5000)),
        ("garbage_obj", "g.obj", rng.bytes(5000)),
        ("garbage_off", "g.off", b"OFF\n" + rng.bytes(3000)),
        (
            "nan_obj",
            "nan.obj",
            b"v nan 0 0\nv 0 nan 0\nv 0 0 1\nv 1 1 1\nf 1 2 3\nf 1 3 4\nf 2 3 4\nf 1 2 4\n",
        ),
        ("huge_count_stl", "h.stl", _stl_header(0xFFFFFFFF) + _stl_faces(4, rng)),
        ("huge_count_ply", "h.ply", _ply_huge()),
        ("huge_count_off", "h.off", b"OFF\n2000000000 2000000000 0\n0 0 0\n"),
        ("glb_gigabytes", "big.glb", _glb_gigabytes()),
        ("one_triangle", "one.obj", b"v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 3\n"),
        ("empty", "e.stl", b""),
        ("ascii_stl_no_facets", "a.stl", b"solid x\nendsolid x\n"),
    ]


@pytest.mark.parametrize(("case", "name", "data"), _malformed(), ids=[c[0] for c in _malformed()])
def test_malformed_mesh_is_a_4xx_in_bounded_time(
    server: Server, http: httpx.Client, case: str, name: str, data: bytes
) -> None:
    before = rss_mb(server.proc.pid)
    t0 = time.perf_counter()
    r = http.post("/v1/labels", **mesh_files(data, name=name, params=labels_params()))
    elapsed = time.perf_counter() - t0
    body = assert_error_shape(r, (400, 413, 422))
    assert body["code"] not in ("internal_error", "invalid_params"), body
    assert elapsed < 10.0, (case, elapsed)
    assert rss_mb(server.proc.pid) - before < 300.0, case
    assert http.get("/v1/health").status_code == 200


def test_too_many_faces_is_refused_from_the_header(http: httpx.Client) -> None:
    # 600k faces (30 MB) under the 50 MB upload limit but over the 500k face limit.
    rng = np.random.default_rng(1)
    data = _stl_header(600_000) + _stl_faces(600_000, rng)
    t0 = time.perf_counter()
    r = http.post("/v1/labels", **mesh_files(data, name="many.stl", params=labels_params()))
    assert_error_shape(r, (413, 422), "too_many_faces")
    assert time.perf_counter() - t0 < 15.0


def test_ten_million_faces_stop_at_the_upload_limit_while_streaming(server: Server) -> None:
    """A 1e7-face binary STL (500 MB) sent chunked, with no Content-Length, over a raw socket: the
    413 arrives once about 50 MB have been sent, while the client is still sending, and the
    server's memory does not grow by the upload."""
    n_faces, chunk_faces = 10_000_000, 20_000
    face = np.zeros(1, dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]).tobytes()
    chunk = face * chunk_faces  # 1 MB

    def chunked(data: bytes) -> bytes:
        return f"{len(data):x}\r\n".encode() + data + b"\r\n"

    before = rss_mb(server.proc.pid)
    sent, response = 0, b""
    t0 = time.perf_counter()
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as sock:
        sock.sendall(
            b"POST /v1/labels HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n"
            b"Content-Type: multipart/form-data; boundary=fgb\r\n\r\n"
        )
        sock.sendall(
            chunked(
                b'--fgb\r\nContent-Disposition: form-data; name="mesh"; filename="big.stl"\r\n\r\n'
                + _stl_header(n_faces)
            )
        )
        try:
            for _ in range(n_faces // chunk_faces):
                if select.select([sock], [], [], 0)[0]:
                    break  # the server answered while we were still sending
                sock.sendall(chunked(chunk))
                sent += len(chunk)
        except (BrokenPipeError, ConnectionResetError):
            pass
        sock.settimeout(10)
        try:
            while b"\r\n\r\n" not in response or not response.rstrip().endswith(b"}"):
                part = sock.recv(65536)
                if not part:
                    break
                response += part
        except (TimeoutError, ConnectionResetError):
            pass
    assert response.startswith(b"HTTP/1.1 413"), response[:200]
    assert b"payload_too_large" in response
    limit = 50 * 2**20
    assert sent < limit + 32 * 2**20, f"sent {sent / 2**20:.0f} MB before the 413"
    assert time.perf_counter() - t0 < 30.0
    assert rss_mb(server.proc.pid) - before < 200.0
    assert httpx.get(server.url + "/v1/health").status_code == 200


def test_declared_length_over_the_limit_is_refused_at_once(server: Server) -> None:
    """Content-Length of 60 MB: the 413 comes back before any of the body is sent."""
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as sock:
        sock.sendall(
            b"POST /v1/labels HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            + f"Content-Length: {60 * 2**20}\r\n\r\n".encode()
        )
        response = b""
        while not response.rstrip().endswith(b"}"):
            part = sock.recv(65536)
            if not part:
                break
            response += part
    assert response.startswith(b"HTTP/1.1 413"), response[:200]
    assert json.loads(response.split(b"\r\n\r\n", 1)[1])["code"] == "payload_too_large"


def test_json_body_mesh_is_validated(http: httpx.Client) -> None:
    b64 = base64.b64encode(b"v nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n").decode()
    r = http.post(
        "/v1/labels", json={"mesh": {"format": "obj", "data_base64": b64}, "hands": [ZERO_HAND]}
    )
    assert_error_shape(r, (400, 422))


# ------------------------------------------------------------------------------------------- jobs


def test_job_routes_and_queue_limit(http: httpx.Client) -> None:
    assert_error_shape(http.get("/v1/jobs/doesnotexist"), 404, "job_not_found")
    assert_error_shape(http.delete("/v1/jobs/doesnotexist"), 404, "job_not_found")
    assert_error_shape(http.get("/v1/jobs", params={"status": "bogus"}), 422, "invalid_params")
    ids = []
    for _ in range(2):  # FORCEGRASP_QUEUE_MAX=2 and no workers: both stay queued
        r = http.post(
            "/v1/labels", **mesh_files(cylinder_obj(), name="cyl.obj", params=labels_params())
        )
        assert r.status_code == 202, r.text
        assert r.headers["location"] == f"/v1/jobs/{r.json()['job_id']}"
        ids.append(r.json()["job_id"])
    r = http.post(
        "/v1/labels", **mesh_files(cylinder_obj(), name="cyl.obj", params=labels_params())
    )
    assert_error_shape(r, 429, "queue_full")
    assert "retry-after" in r.headers
    job = http.get(f"/v1/jobs/{ids[0]}").json()
    assert job["status"] == "queued" and job["kind"] == "labels" and job["progress"] == 0.0
    listed = http.get("/v1/jobs", params={"status": "queued"}).json()["jobs"]
    assert {j["id"] for j in listed} >= set(ids)
    # cancel both: a cancelled job frees its queue slot and cannot be cancelled twice
    for i in ids:
        c = http.delete(f"/v1/jobs/{i}")
        assert c.status_code == 200 and c.json()["status"] == "cancelled"
        assert c.json()["error"]["code"] == "cancelled"
        assert_error_shape(http.delete(f"/v1/jobs/{i}"), 409, "job_finished")
    r = http.post(
        "/v1/labels", **mesh_files(cylinder_obj(), name="cyl.obj", params=labels_params())
    )
    assert r.status_code == 202
    http.delete(f"/v1/jobs/{r.json()['job_id']}")


# ------------------------------------------------------------------------------------------ keys


def test_api_keys_guard_every_route_but_health(tmp_path: Path) -> None:
    s = Server(tmp_path, workers=0, env={"FORCEGRASP_API_KEYS": "k-one, k-two"})
    try:
        with httpx.Client(base_url=s.url, timeout=30) as c:
            assert c.get("/v1/health").status_code == 200
            routes = [
                ("GET", "/v1/ready"),
                ("GET", "/v1/jobs"),
                ("GET", "/v1/jobs/x"),
                ("DELETE", "/v1/jobs/x"),
                ("POST", "/v1/grasps"),
                ("POST", "/v1/stability"),
                ("POST", "/v1/labels"),
                ("GET", "/openapi.json"),
            ]
            for method, path in routes:
                assert_error_shape(c.request(method, path), 401, "unauthorized")
                assert_error_shape(
                    c.request(method, path, headers={"Authorization": "Bearer wrong"}),
                    403,
                    "forbidden",
                )
                assert_error_shape(c.request(method, path, headers={"X-API-Key": "k-on"}), 403)
            ok = {"Authorization": "Bearer k-two"}
            assert c.get("/v1/jobs", headers=ok).status_code == 200
            assert c.get("/v1/jobs", headers={"X-API-Key": "k-one"}).status_code == 200
            assert_error_shape(c.get("/v1/jobs/x", headers=ok), 404, "job_not_found")
            spec = c.get("/openapi.json", headers=ok).json()
            assert set(spec["components"]["securitySchemes"]) == {"bearer", "apiKey"}
            assert "security" in spec["paths"]["/v1/labels"]["post"]
            assert "security" not in spec["paths"]["/v1/health"]["get"]
    finally:
        s.stop()


def test_settings_from_env_are_validated() -> None:
    from forcegrasp.service.settings import Settings, SettingsError

    s = Settings.from_env(
        {
            "FORCEGRASP_API_KEYS": "a, b,,",
            "FORCEGRASP_MAX_UPLOAD_MB": "2.5",
            "FORCEGRASP_WORKERS": "3",
        }
    )
    assert s.api_keys == ("a", "b") and s.max_upload_bytes == int(2.5 * 2**20) and s.workers == 3
    assert s.describe()["api_keys"] == "2 key(s)"
    with pytest.raises(SettingsError, match="FORCEGRASP_QUEUE_MAX"):
        Settings.from_env({"FORCEGRASP_QUEUE_MAX": "0"})
    with pytest.raises(SettingsError, match="FORCEGRASP_JOB_LEASE_S"):
        Settings.from_env({"FORCEGRASP_JOB_LEASE_S": "soon"})
    assert math.isclose(Settings.from_env({}).max_upload_mb, 50.0)
