"""MANO end to end, on a synthetic file in MANO's pickle layout (no MANO file is shipped):
``smplx.MANO`` and forcegrasp's ``HandLayer.from_mano`` give the same vertices for the same
parameters (with the documented mapping of smplx's pose mean and PCA options), and
``forcegrasp serve --mano`` / ``FORCEGRASP_MANO_PATH`` / ``forcegrasp generate --mano`` serve grasps
on it whose parameters, fed to ``smplx.MANO`` with the same file, give the vertices the service
returned (``return_mesh``) within 1e-5 m.

The file holds plain numpy arrays and a scipy sparse regressor: smplx unpickles with the standard
unpickler, so a file that references chumpy (as the distributed ``MANO_RIGHT.pkl`` does) needs
chumpy installed for smplx, while forcegrasp reads both (``tests/test_hand_mano.py`` covers the
chumpy layout).
"""

from __future__ import annotations

import base64
import json
import pickle
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
import scipy.sparse
import torch
import trimesh
from test_service_harness import REPO, Server, _env

from forcegrasp.model.hand import HandLayer
from forcegrasp.model.hand import io as hand_io
from forcegrasp.model.hand.constants import PARENTS

smplx = pytest.importorskip("smplx", reason="pip install smplx (the test extra has it)")


def write_mano_pickle(path: Path, seed: int = 0) -> dict:
    """A MANO-layout right hand: the open hand's mesh and skinning, a sparse joint regressor,
    random shape and pose blend shapes, an orthonormal PCA pose basis and a pose mean."""
    base = hand_io.load_hand_npz(hand_io.default_hand_path())
    rng = np.random.default_rng(seed)
    v = np.asarray(base.v_template, dtype=np.float64)
    nv = len(v)
    reg = np.zeros((16, nv))
    for j in range(16):
        near = np.argsort(np.linalg.norm(v - base.j_template[j], axis=1))[:4]
        reg[j, near] = 0.25
    fields = {
        "v_template": v,
        "f": np.asarray(base.faces, dtype=np.uint32),
        "J_regressor": scipy.sparse.csc_matrix(reg),
        "weights": np.asarray(base.weights, dtype=np.float64),
        "kintree_table": np.array([[4294967295, *PARENTS[1:]], list(range(16))], dtype=np.int64),
        "shapedirs": rng.normal(0, 2e-3, (nv, 3, 10)),
        "posedirs": rng.normal(0, 1e-3, (nv, 3, 135)),
        "hands_components": np.linalg.qr(rng.normal(size=(45, 45)))[0].T,
        "hands_mean": rng.normal(0, 0.1, 45),
        "bs_style": "lbs",
        "bs_type": "lrotmin",
    }
    path.write_bytes(pickle.dumps(fields, protocol=2))
    return fields


@pytest.fixture(scope="module")
def mano_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    path = tmp_path_factory.mktemp("mano") / "MANO_RIGHT.pkl"
    return path, write_mano_pickle(path)


def _smplx(path: Path, **kw: object) -> torch.nn.Module:
    return smplx.MANO(str(path), is_rhand=True, num_betas=10, **kw)


def _t(x: object, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=dtype).reshape(1, -1)


def test_layer_and_smplx_agree_with_the_pose_mean_and_pca_mapping(mano_file) -> None:
    path, fields = mano_file
    rng = np.random.default_rng(3)
    go, pose = rng.normal(0, 0.6, 3), rng.normal(0, 0.4, 45)
    betas, transl = rng.normal(0, 1.0, 10), rng.normal(0, 0.2, 3)
    ours = HandLayer.from_mano(path, dtype=torch.float64)
    with torch.no_grad():
        o = ours(
            _t(go, torch.float64),
            _t(pose, torch.float64),
            _t(betas, torch.float64),
            _t(transl, torch.float64),
        )
    args = {"betas": _t(betas), "global_orient": _t(go), "transl": _t(transl)}
    with torch.no_grad():
        # forcegrasp's hand_pose is the full pose: smplx with use_pca=False, flat_hand_mean=True
        s_flat = _smplx(path, use_pca=False, flat_hand_mean=True)(hand_pose=_t(pose), **args)
        # smplx's default flat_hand_mean=False adds hands_mean: pass pose - hands_mean
        s_mean = _smplx(path, use_pca=False, flat_hand_mean=False)(
            hand_pose=_t(pose - fields["hands_mean"]), **args
        )
    ref = o.vertices[0].numpy()
    assert np.abs(s_flat.vertices[0].numpy() - ref).max() < 1e-5
    assert np.abs(s_mean.vertices[0].numpy() - ref).max() < 1e-5
    assert np.abs(s_flat.joints[0].numpy() - o.joints[0, :16].numpy()).max() < 1e-5
    # forgetting the mapping is visibly wrong
    with torch.no_grad():
        wrong = _smplx(path, use_pca=False, flat_hand_mean=False)(hand_pose=_t(pose), **args)
    assert np.abs(wrong.vertices[0].numpy() - ref).max() > 1e-3

    # PCA: the same coefficients on both sides (smplx ignores use_pca when num_pca_comps == 45)
    coeffs = rng.normal(0, 1.0, 6)
    pca = HandLayer.from_mano(path, use_pca=True, num_pca_comps=6, flat_hand_mean=False)
    with torch.no_grad():
        op = pca(_t(go), _t(coeffs), _t(betas), _t(transl))
        sp = _smplx(path, use_pca=True, num_pca_comps=6, flat_hand_mean=False)(
            hand_pose=_t(coeffs), **args
        )
    assert np.abs(sp.vertices[0].numpy() - op.vertices[0].numpy()).max() < 1e-5
    # what a PCA layer's output reports as hand_pose is the full pose: smplx flat, no PCA
    with torch.no_grad():
        full = _smplx(path, use_pca=False, flat_hand_mean=True)(hand_pose=op.hand_pose, **args)
    assert np.abs(full.vertices[0].numpy() - op.vertices[0].numpy()).max() < 1e-5


def _decode_vertices(mesh: dict) -> np.ndarray:
    return np.frombuffer(base64.b64decode(mesh["vertices"]), dtype="<f4").reshape(mesh["shape"])


def _assert_smplx_reproduces(path: Path, grasp: dict) -> float:
    h = grasp["hand"]
    assert h["model"] == "mano"
    with torch.no_grad():
        out = _smplx(path, use_pca=False, flat_hand_mean=True)(
            betas=_t(h["betas"]),
            global_orient=_t(h["global_orient"]),
            hand_pose=_t(h["hand_pose"]),
            transl=_t(h["transl"]),
        )
    err = float(np.abs(out.vertices[0].numpy() - _decode_vertices(grasp["mesh"])).max())
    assert err < 1e-5, err
    return err


@pytest.fixture(scope="module")
def mano_server(mano_file, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    path, _ = mano_file
    env = {"FORCEGRASP_METHODS": "heuristic-wrap", "FORCEGRASP_SYNC_MAX_N": "1"}
    s = Server(tmp_path_factory.mktemp("mano-srv"), workers=1, env=env, args=["--mano", str(path)])
    s.wait_ready()
    yield s
    s.stop()


def _mesh_upload(tmp: Path) -> dict:
    t = trimesh.transformations.rotation_matrix(0.5, [0.3, 1.0, 0.1])
    t[:3, 3] = [0.2, 0.1, -0.3]
    m = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=24).apply_transform(t)
    return {"mesh": ("c.stl", bytes(m.export(file_type="stl")))}


def test_serve_mano_answers_on_the_users_hand_and_smplx_agrees(
    mano_server: Server, mano_file, tmp_path: Path
) -> None:
    path, fields = mano_file
    url = mano_server.url
    ready = httpx.get(url + "/v1/ready", timeout=10).json()
    assert ready["hand"] == "mano"
    hand = httpx.get(url + "/v1/hand", timeout=10).json()
    assert hand["model"] == "mano" and hand["num_vertices"] == len(fields["v_template"])
    faces = np.frombuffer(base64.b64decode(hand["faces"]), "<i4").reshape(hand["faces_shape"])
    np.testing.assert_array_equal(faces, fields["f"].astype(np.int64))

    params = {"n": 1, "method": "heuristic-wrap", "seed": 4, "return_mesh": True}
    r = httpx.post(
        url + "/v1/grasps",
        files=_mesh_upload(tmp_path),
        data={"params": json.dumps(params)},
        timeout=120,
    )
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["hand_model"] == "mano"
    _assert_smplx_reproduces(path, body["grasps"][0])

    # n above FORCEGRASP_SYNC_MAX_N: queued, run by the worker process, which got the hand from
    # the settings as FORCEGRASP_MANO_PATH
    r = httpx.post(
        url + "/v1/grasps",
        files=_mesh_upload(tmp_path),
        data={"params": json.dumps({**params, "n": 2})},
        timeout=120,
    )
    assert r.status_code == 202, r.text
    job_url = url + r.json()["url"] if r.json()["url"].startswith("/") else r.json()["url"]
    for _ in range(600):
        job = httpx.get(job_url, timeout=10).json()
        if job["status"] in ("succeeded", "failed", "cancelled"):
            break
        __import__("time").sleep(0.2)
    assert job["status"] == "succeeded", job
    assert job["result"]["hand_model"] == "mano" and len(job["result"]["grasps"]) == 2
    for g in job["result"]["grasps"]:
        _assert_smplx_reproduces(path, g)

    # hands for the scores name their model: the open hand's are refused by a MANO service
    g0 = body["grasps"][0]["hand"]
    for model, code in (("mano", 200), ("anny-open-right", 422)):
        r = httpx.post(
            url + "/v1/stability",
            files=_mesh_upload(tmp_path),
            data={"params": json.dumps({"hands": [{**g0, "model": model}]})},
            timeout=120,
        )
        assert r.status_code == code, r.text


def _cli(args: list[str], env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "forcegrasp.cli", *args],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=_env(env or {}),
        timeout=300,
    )


def test_generate_mano_and_the_env_variable(mano_file, tmp_path: Path) -> None:
    path, fields = mano_file
    mesh = tmp_path / "box.stl"
    trimesh.creation.box((0.05, 0.06, 0.08)).export(mesh)
    out = tmp_path / "out"
    r = _cli(
        [
            "generate",
            str(mesh),
            "--mano",
            str(path),
            "--method",
            "heuristic-wrap",
            "--n",
            "1",
            "--out",
            str(out),
        ]
    )
    assert r.returncode == 0, r.stderr
    body = json.loads((out / "grasps.json").read_text())
    assert body["hand_model"] == "mano" and body["grasps"][0]["hand"]["model"] == "mano"
    ply = trimesh.load(out / "grasp_000.ply", process=False)
    assert len(ply.vertices) == len(fields["v_template"])

    # FORCEGRASP_MANO_PATH: what `serve --check` loads, and a missing file is a clear error
    r = _cli(
        ["serve", "--check"],
        {
            "FORCEGRASP_MANO_PATH": str(path),
            "FORCEGRASP_METHODS": "palm-under",
            "FORCEGRASP_DATA_DIR": str(tmp_path / "d"),
        },
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert json.loads(r.stdout)["hand"] == "mano"
    r = _cli(["serve", "--mano", str(tmp_path / "missing.pkl")])
    assert r.returncode == 2 and "no such file" in r.stderr
    bad = tmp_path / "bad.pkl"
    bad.write_bytes(b"not a pickle")
    r = _cli(["generate", str(mesh), "--mano", str(bad), "--out", str(out)])
    assert r.returncode == 2 and "--mano" in r.stderr
