"""Bad uploads through a real server: the status, the code, the message and the API's peak memory.

The files are those of ``test_objects_bad_input`` (every class of issue 13: huge declared counts in
GLB accessors, sparse or not, referenced or not; truncated files of every format; indices 0, past
the end or negative before the first; bytes that are not an STL, or a PNG, named ``.stl``).
"""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import pytest
import trimesh
from test_objects_bad_input import CASES, RAW_LIBRARY_TEXT
from test_service_harness import Server, mesh_files

# Names the upload gets: the extension of its declared type.
EXT = {"obj": "obj", "off": "off", "ply": "ply", "stl": "stl", "glb": "glb", "gltf": "gltf"}
# The API's peak RSS (VmHWM) may rise by at most this much over all the bad files together: the
# 808-byte GLB of the issue alone made it allocate 1.5 GB.
PEAK_BOUND_MB = 100.0


def vm_hwm_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmHWM")


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Server:
    srv = Server(tmp_path_factory.mktemp("bad"), env={"FORCEGRASP_METHODS": "heuristic-wrap"})
    try:
        assert srv.wait_ready()["ready"] is True
        yield srv  # type: ignore[misc]
    finally:
        srv.stop()


def test_every_bad_file_gets_its_status_and_code_with_bounded_memory(server: Server) -> None:
    params = json.dumps({"n": 1, "method": "heuristic-wrap"})
    # One good request first, so the peak below is the serving process's, not the start's.
    good = bytes(trimesh.creation.icosphere(subdivisions=2, radius=0.04).export(file_type="stl"))
    with httpx.Client(base_url=server.url, timeout=60) as c:
        r = c.post("/v1/grasps", **mesh_files(good, "ball.stl", params))
        assert r.status_code == 200, r.text[:300]
        obj = r.json()["object"]
        assert obj["watertight"] is True and obj["repairs"]["merged_vertices"] > 0
        peak0 = vm_hwm_mb(server.proc.pid)
        for label, data, ft, err in CASES:
            r = c.post("/v1/grasps", **mesh_files(data, f"upload.{EXT[ft]}", params))
            assert r.status_code == err.http_status, (label, r.status_code, r.text[:300])
            body = r.json()
            assert body["code"] == err.code, (label, body)
            assert not RAW_LIBRARY_TEXT.search(body["message"]), (label, body["message"])
        peak1 = vm_hwm_mb(server.proc.pid)
    assert peak1 - peak0 < PEAK_BOUND_MB, (peak0, peak1)


def test_random_bytes_named_stl_are_not_too_many_faces(server: Server) -> None:
    import numpy as np

    params = json.dumps({"n": 1, "method": "heuristic-wrap"})
    rng = np.random.default_rng(1)
    with httpx.Client(base_url=server.url, timeout=60) as c:
        for k in range(5):
            data = rng.integers(0, 256, 2000 + 997 * k).astype(np.uint8).tobytes()
            r = c.post("/v1/grasps", **mesh_files(data, "random.stl", params))
            assert r.status_code == 400 and r.json()["code"] == "corrupt_mesh", r.text[:300]
            assert "not an STL" in r.json()["message"]
