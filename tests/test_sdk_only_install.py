"""The SDK alone: ``pip install .`` with no extras into a new virtualenv (httpx and pydantic, no
numpy, no torch), then that virtualenv's Python turns a real ``POST /v1/grasps`` answer from a real
server on 127.0.0.1 into a PLY of the hand and the posted object, which trimesh (here, in the test
process) loads with the right vertex and face counts.

The install needs the package index for httpx, pydantic and the build backend (pip's cache makes
a second run quick).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import trimesh
from test_service_harness import REPO, Server

SOURCES = ("pyproject.toml", "README.md", "forcegrasp", "model", "service", "clients")

SCRIPT = textwrap.dedent(
    """
    import importlib.util, json, sys
    from forcegrasp.client import Client

    heavy = [m for m in ("numpy", "torch", "trimesh") if importlib.util.find_spec(m) is not None]
    assert not heavy, f"the SDK-only install has {heavy}"
    url, mesh, out = sys.argv[1:4]
    with Client(url, timeout_s=120) as fg:
        res = fg.generate(mesh, n=1, method="heuristic-wrap", seed=2, return_mesh=True)
        g = res.grasps[0]
        g.save_ply(out, object=mesh)
        hand = fg.hand()
    import forcegrasp
    print(json.dumps({"num_vertices": hand.num_vertices, "num_faces": hand.num_faces,
                      "tips": hand.tip_vertex_ids, "joints": g.joints,
                      "where": forcegrasp.__file__}))
    """
)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    s = Server(
        tmp_path_factory.mktemp("sdkonly"), workers=0, env={"FORCEGRASP_METHODS": "heuristic-wrap"}
    )
    s.wait_ready()
    yield s
    s.stop()


def _sdk_venv(tmp: Path) -> Path:
    src = tmp / "src"
    src.mkdir()
    for name in SOURCES:
        s = REPO / name
        if s.is_dir():
            shutil.copytree(
                s, src / name, symlinks=True, ignore=shutil.ignore_patterns("__pycache__")
            )
        else:
            shutil.copy2(s, src / name)
    venv = tmp / "venv"
    base = shutil.which("python3.11") or sys.executable
    subprocess.run([base, "-m", "venv", str(venv)], check=True)
    r = subprocess.run(
        [str(venv / "bin/python"), "-m", "pip", "install", "-q", str(src)],
        capture_output=True,
        text=True,
        env=_clean_env(),
    )
    assert r.returncode == 0, r.stdout + r.stderr
    return venv


def _clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}


def test_sdk_only_virtualenv_writes_a_ply_trimesh_loads(server: Server, tmp_path: Path) -> None:
    venv = _sdk_venv(tmp_path)
    obj = trimesh.creation.capsule(height=0.08, radius=0.03, count=[12, 12])
    mesh = tmp_path / "capsule_mm.obj"
    obj.copy().apply_scale(1000.0).export(mesh)  # a millimetre OBJ: the PLY must be in metres
    out = tmp_path / "grasp.ply"
    r = subprocess.run(
        [str(venv / "bin/python"), "-c", SCRIPT, server.url, str(mesh), str(out)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_clean_env(),
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    info = json.loads(r.stdout.strip().splitlines()[-1])
    assert info["where"].startswith(str(venv)), info["where"]  # the installed copy ran
    ply = trimesh.load(out, process=False)
    nv, nf = info["num_vertices"], info["num_faces"]
    assert len(ply.vertices) == nv + len(obj.vertices)
    assert len(ply.faces) == nf + len(obj.faces)
    hand_v = np.asarray(ply.vertices[:nv])
    np.testing.assert_allclose(hand_v[info["tips"]], np.asarray(info["joints"])[16:], atol=2e-6)
    np.testing.assert_allclose(ply.vertices[nv:].max(0), obj.bounds[1], atol=1e-6)
