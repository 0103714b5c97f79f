"""A method that makes no grasp for a valid input answers with a clear error, not a traceback or a
500: a real server and the real CLI, with a real (crafted) generator checkpoint whose contact head
predicts no contact anywhere, so ``force-aware`` fails in keypoint selection."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
import torch
import trimesh
from generator_configs import TINY_GENERATOR
from test_service_harness import REPO, Server, mesh_files

from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator import ForceAwareGenerator
from forcegrasp.model.generator.train import save_checkpoint


@pytest.fixture(scope="module")
def no_contact_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    model = ForceAwareGenerator(TINY_GENERATOR)
    last = model.contact_vae.dec[-1]
    with torch.no_grad():  # logit -30 at every point: contact likelihood 1e-13
        last.weight.zero_()
        last.bias.fill_(-30.0)
    path = tmp_path_factory.mktemp("ckpt") / "no_contact.pt"
    save_checkpoint(path, model, ForceBins())
    return path


def _ball() -> bytes:
    return bytes(trimesh.creation.icosphere(subdivisions=2, radius=0.04).export(file_type="stl"))


def test_service_answers_422_generation_failed(no_contact_checkpoint: Path, tmp_path: Path) -> None:
    env = {
        "FORCEGRASP_METHODS": "force-aware",
        "FORCEGRASP_GENERATOR_CHECKPOINT": str(no_contact_checkpoint),
    }
    srv = Server(tmp_path, env=env)
    try:
        assert srv.wait_ready()["ready"] is True
        params = json.dumps({"n": 1, "method": "force-aware", "seed": 0})
        with httpx.Client(base_url=srv.url, timeout=120) as c:
            r = c.post("/v1/grasps", **mesh_files(_ball(), "ball.stl", params))
            assert r.status_code == 422, r.text[:300]
            body = r.json()
            assert body["code"] == "generation_failed", body
            assert "no contact" in body["message"], body
            assert c.get("/v1/health").status_code == 200  # the server is still there
    finally:
        srv.stop()


def test_cli_says_why_without_a_traceback(no_contact_checkpoint: Path, tmp_path: Path) -> None:
    mesh = tmp_path / "ball.stl"
    mesh.write_bytes(_ball())
    env = {
        **os.environ,
        "PYTHONPATH": str(REPO),
        "FORCEGRASP_GENERATOR_CHECKPOINT": str(no_contact_checkpoint),
    }
    r = subprocess.run(
        [sys.executable, "-m", "forcegrasp.cli", "generate", str(mesh), "--method", "force-aware",
         "--n", "1", "--out", str(tmp_path / "out")],
        capture_output=True, text=True, env=env, timeout=300, check=False,
    )  # fmt: skip
    assert r.returncode == 1, r.stderr[-2000:]
    assert "made no grasp" in r.stderr and "no contact" in r.stderr, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out" / "grasps.json").exists()
