"""The SDK against the real server: typed results, frames (a moved mesh moves its grasps with it),
queued generation and labelling jobs with progress, the async client, clear exceptions, API keys,
and retries with backoff on 429."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import trimesh
from test_service_harness import Server

from forcegrasp import api
from forcegrasp.client import (
    AsyncClient,
    BadRequest,
    Client,
    JobFailed,
    NotFound,
    RateLimited,
    RetryPolicy,
    Unauthorized,
)

ENV = {
    "FORCEGRASP_METHODS": "heuristic-wrap,palm-under",
    "FORCEGRASP_SYNC_MAX_N": "2",
    "FORCEGRASP_JOB_LEASE_S": "5",
}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    s = Server(tmp_path_factory.mktemp("sdk"), workers=1, env=ENV)
    s.wait_ready()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def fg(server: Server) -> Iterator[Client]:
    with Client(server.url, timeout_s=120) as c:
        yield c


def cylinder() -> trimesh.Trimesh:
    return trimesh.creation.cylinder(radius=0.035, height=0.12, sections=32)


def test_client_import_is_light() -> None:
    code = (
        "import sys, forcegrasp.client; "
        "bad = [m for m in ('torch', 'numpy', 'trimesh', 'fastapi', 'huey', 'mujoco') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_generate_typed_and_in_the_callers_frame(fg: Client, tmp_path: Path) -> None:
    assert fg.health().status == "ok"
    ready = fg.wait_ready(60)
    assert ready.methods == {"heuristic-wrap": "loaded", "palm-under": "loaded"}
    base = fg.generate(cylinder(), n=2, method="heuristic-wrap", seed=3)
    assert isinstance(base, api.GenerateResponse) and len(base.grasps) == 2
    assert base.object.units_detected == "m" and base.object.face_count == len(cylinder().faces)
    # the same mesh translated: the canonical frame is the same, so the grasps come back moved
    # by exactly that translation (joints in the caller's frame, metres)
    shift = np.array([0.4, -0.3, 1.2])
    path = tmp_path / "moved.stl"
    cylinder().apply_translation(shift).export(path)
    res = fg.generate(path, n=2, method="heuristic-wrap", seed=3)
    for a, b in zip(base.grasps, res.grasps, strict=True):
        np.testing.assert_allclose(np.asarray(b.joints), np.asarray(a.joints) + shift, atol=2e-4)
        np.testing.assert_allclose(b.hand.transl, np.asarray(a.hand.transl) + shift, atol=2e-4)
        np.testing.assert_allclose(b.hand.global_orient, a.hand.global_orient, atol=1e-4)
    # turned by a rigid T with gravity turned too: the base hands, moved by T (with the hand
    # layer's transform_params), touch the turned object exactly as the base hands touch the
    # original one: same penetration depth
    import torch

    from forcegrasp.model.hand import HandLayer

    t = trimesh.transformations.rotation_matrix(0.9, [0.2, 1.0, 0.3])
    t[:3, 3] = shift
    g = t[:3, :3] @ np.array([0.0, 0.0, -1.0])
    layer = HandLayer.default()
    # pushed 6 mm up into the cylinder (the palm is under it), the hands penetrate it: the depths
    # compared below are not zero, so a hand left in the wrong frame shows
    pushed = [
        gr.hand.model_copy(update={"transl": (np.asarray(gr.hand.transl) + [0, 0, 0.006]).tolist()})
        for gr in base.grasps
    ]
    turned = []
    for h in pushed:
        go, tr = layer.transform_params(
            torch.tensor([h.global_orient]),
            torch.tensor([h.transl]),
            torch.tensor([h.betas]),
            torch.tensor(t, dtype=torch.float32),
        )
        turned.append(
            h.model_copy(update={"global_orient": go[0].tolist(), "transl": tr[0].tolist()})
        )
    s0 = fg.stability(cylinder(), pushed)
    s1 = fg.stability(cylinder().apply_transform(t), turned, gravity=tuple(g))
    for r0, r1 in zip(s0.results, s1.results, strict=True):
        assert r0.in_contact and r1.in_contact
        assert r0.penetration_depth_mm is not None and r0.penetration_depth_mm > 0.3
        assert r1.penetration_depth_mm == pytest.approx(r0.penetration_depth_mm, abs=0.2)
    # a millimetre file: detected, reported, and the hands come back in metres on the same axes
    mm = cylinder().apply_scale(1000.0)
    res_mm = fg.generate(
        bytes(mm.export(file_type="stl")), format="stl", n=2, method="heuristic-wrap", seed=3
    )
    assert res_mm.object.units_detected == "mm" and res_mm.object.scale_applied == pytest.approx(
        0.001
    )
    for a, b in zip(base.grasps, res_mm.grasps, strict=True):
        np.testing.assert_allclose(np.asarray(b.joints), np.asarray(a.joints), atol=2e-4)


def test_queued_generation_labels_and_stability(fg: Client) -> None:
    seen: list[float] = []
    res = fg.generate(
        cylinder(), n=3, method="heuristic-wrap", progress=seen.append
    )  # n > 2: queued
    assert isinstance(res, api.GenerateResponse) and len(res.grasps) == 3
    assert seen and seen[-1] == 1.0
    hands = [g.hand for g in res.grasps[:2]]
    scores = fg.stability(cylinder(), hands)
    assert isinstance(scores, api.StabilityResponse) and len(scores.results) == 2
    assert all(s.in_contact for s in scores.results)
    job = fg.submit_labels(cylinder(), hands)
    progress: list[float] = []
    labels = job.wait(progress=progress.append, timeout_s=120)
    assert isinstance(labels, api.LabelResult) and len(labels.labels) == 2
    assert progress[-1] == 1.0 and job.status == api.JobStatus.succeeded
    assert any(j.id == job.id for j in fg.jobs(status="succeeded"))


def test_errors_are_exceptions_with_codes(fg: Client) -> None:
    with pytest.raises(BadRequest) as e:
        truncated = b"\0" * 80 + (1000).to_bytes(4, "little") + b"\0" * 500  # claims 1000 faces
        fg.generate(truncated, format="stl", n=1, method="heuristic-wrap")
    assert e.value.status in (400, 422) and e.value.code == "truncated_mesh"
    with pytest.raises(BadRequest) as e2:
        fg.generate(cylinder(), n=1, method="no-such-method")
    assert e2.value.code == "unknown_method"
    with pytest.raises(NotFound):
        fg.job("0123456789abcdef")
    with pytest.raises(ValueError):
        api.HandParams(global_orient=[0, 0], hand_pose=[0] * 45, transl=[0, 0, 0])
    job = fg.submit_labels(
        cylinder(), [{"global_orient": [0, 0, 0], "hand_pose": [0] * 45, "transl": [0, 0, 1.0]}]
    )
    lab = job.wait(timeout_s=120)  # a hand 1 m away: labelled, not in contact, unstable
    assert lab.labels[0].contacts == [] and lab.labels[0].stable is False


def test_stability_of_extreme_but_valid_hands(fg: Client) -> None:
    """A hand 10 km away and a hand twisted to the bounds: scored, not a crash. The far hand leaves
    the object in free fall: about 10.4 cm in the GraspTTA protocol's 35 steps, not in contact."""
    far = {"global_orient": [0, 0, 0], "hand_pose": [0] * 45, "transl": [1e4, 0, 0]}
    twisted = {
        "global_orient": [12.0, -12.0, 12.0],
        "hand_pose": [12.0] * 45,
        "betas": [10.0] * 10,
        "transl": [0, 0, 0.05],
    }
    res = fg.stability(cylinder(), [far, twisted])
    s_far = res.results[0]
    assert s_far.in_contact is False and s_far.stable is False
    assert s_far.displacement_cm == pytest.approx(10.4, rel=0.06)
    assert fg.health().status == "ok"


def test_async_client(server: Server) -> None:
    async def main() -> tuple[api.GenerateResponse, api.Job]:
        async with AsyncClient(server.url, timeout_s=120) as ac:
            assert (await ac.health()).status == "ok"
            assert (await ac.wait_ready(60)).ready is True
            res = await ac.generate(cylinder(), n=1, method="palm-under")
            job = await ac.submit_labels(cylinder(), [res.grasps[0].hand])
            assert job.status == api.JobStatus.queued  # just submitted, nothing fetched yet
            await job.wait(timeout_s=120)
            again = await ac.get_job(job.id)
            assert again.id == job.id and again.status == api.JobStatus.succeeded
            return res, job.record  # type: ignore[return-value]

    res, rec = asyncio.run(main())
    assert res.method == "palm-under" and rec.status == api.JobStatus.succeeded


def test_keys_retries_and_cancel(tmp_path: Path) -> None:
    """API keys, 429 retried with backoff until the queue frees up, and JobFailed on cancel."""
    s = Server(
        tmp_path,
        workers=0,
        env={**ENV, "FORCEGRASP_API_KEYS": "sekrit", "FORCEGRASP_QUEUE_MAX": "1"},
    )
    try:
        with pytest.raises(Unauthorized) as e:
            Client(s.url, api_key="wrong").jobs()
        assert e.value.status == 403
        fg = Client(s.url, api_key="sekrit", retry=RetryPolicy(retries=8, base_s=0.2, max_s=0.5))
        fg.wait_ready(60)
        hand = {"global_orient": [0, 0, 0], "hand_pose": [0] * 45, "transl": [0, 0, 1.0]}
        first = fg.submit_labels(cylinder(), [hand])  # no workers: stays queued, the queue is full
        with pytest.raises(RateLimited) as e429:
            Client(
                s.url, api_key="sekrit", retry=RetryPolicy(retries=1, base_s=0.05, max_s=0.1)
            ).submit_labels(cylinder(), [hand])
        assert e429.value.code == "queue_full"
        # cancel the first job a little later: the retrying client gets through
        timer = threading.Timer(1.0, first.cancel)
        timer.start()
        t0 = time.monotonic()
        second = fg.submit_labels(cylinder(), [hand])
        assert time.monotonic() - t0 >= 0.9
        timer.join()
        with pytest.raises(JobFailed) as jf:
            first.wait(timeout_s=10)
        assert jf.value.code == "cancelled"
        assert second.refresh().status == api.JobStatus.queued
        second.cancel()
        fg.close()
    finally:
        s.stop()
