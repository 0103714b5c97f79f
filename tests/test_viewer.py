"""The browser viewer in a real headless chromium (WebGL on SwiftShader): the static page of
``forcegrasp view`` and the service's ``/viewer`` driven through an upload, checked on the drawn
pixels. The page's ``fgViewer.probe`` casts rays from the camera on the CPU and says where the hand
and the object are in front; the GPU's screenshot must show the hand's and the object's colours
there, before and after switching grasps and turning the view.
"""

from __future__ import annotations

import base64
import json
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
import trimesh
from browser_harness import Chromium, Page, blue, share_matching, skin
from test_service_harness import Server

from forcegrasp.cli import main

pytest.importorskip("matplotlib")

KEY = "viewer-test-key"
ENV = {"FORCEGRASP_METHODS": "heuristic-wrap,force-aware", "FORCEGRASP_API_KEYS": KEY}
AUTH = {"X-API-Key": KEY}


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Chromium]:
    b = Chromium(tmp_path_factory.mktemp("chromium"))
    yield b
    b.stop()


@pytest.fixture()
def page(browser: Chromium) -> Iterator[Page]:
    p = browser.new_page()
    yield p
    p.close()


def _box(path: Path) -> Path:
    trimesh.creation.box((0.05, 0.06, 0.11)).export(path)
    return path


def _shown(page: Page, timeout: float = 60.0) -> None:
    state = page.wait_for(
        "window.fgViewer && ['shown', 'error'].includes(fgViewer.state) && fgViewer.state", timeout
    )
    assert state == "shown", page.eval("fgViewer.message")


def _check_drawn(page: Page, shot: Path | None = None) -> np.ndarray:
    img = page.screenshot(shot)
    probe = page.eval("fgViewer.probe(16)")
    assert len(probe["hand"]) >= 6 and len(probe["object"]) >= 6, probe
    assert share_matching(img, probe["hand"], skin(img)) >= 0.8
    assert share_matching(img, probe["object"], blue(img)) >= 0.8
    return img


def test_static_page_draws_hand_object_forces_and_turns(tmp_path: Path, page: Page) -> None:
    mesh = _box(tmp_path / "box.stl")
    run = tmp_path / "run"
    argv = ["generate", str(mesh), "--n", "2", "--method", "heuristic-wrap", "--out", str(run)]
    assert main(argv) == 0
    # A force map and keypoints for grasp 0 (heuristic-wrap has none): made up here, to check that
    # they are drawn. Points on the box's +y face, the strongest force on the upper ones.
    doc = json.loads((run / "grasps.json").read_text())
    ys = np.linspace(-0.02, 0.02, 9)
    pts = [[float(x), 0.03, float(z)] for x in ys for z in np.linspace(-0.04, 0.04, 9)]
    doc["grasps"][0]["maps"] = {
        "points": pts, "contact": [1.0] * len(pts), "part": [0] * len(pts),
        "force": [max(0.0, p[2] + 0.045) * 40 for p in pts],
    }  # fmt: skip
    doc["grasps"][0]["keypoints"] = {
        "parts": [0], "points": [[0.0, 0.03, 0.0]], "forces": [3.0]
    }  # fmt: skip
    (run / "grasps.json").write_text(json.dumps(doc))
    html = tmp_path / "page.html"
    assert main(["view", str(run / "grasps.json"), "--object", str(mesh), "--out", str(html)]) == 0
    text = html.read_text()
    assert "<script src" not in text and "https://" not in text.split("three-core")[0]

    page.navigate(html.as_uri())
    _shown(page)
    assert page.eval("fgViewer.count") == 2 and page.eval("fgViewer.grasp") == 0
    first = _check_drawn(page, tmp_path / "grasp0.png")
    r, g, b = first[..., 0], first[..., 1], first[..., 2]
    assert ((r > 0.8) & (g > 0.75) & (b < 0.45)).sum() > 30  # the strongest contacts (plasma top)
    assert ((r > 0.5) & (g < 0.2) & (b < 0.25)).sum() > 30  # the keypoint's force arrow

    page.eval("fgViewer.select(1)")
    assert page.eval("fgViewer.grasp") == 1
    second = _check_drawn(page)
    assert np.abs(second - first).mean() > 0.002  # another hand, no force map

    rect = page.eval("fgViewer.probe(1).rect")
    cx, cy = rect[0] + rect[2] / 2, rect[1] + rect[3] / 2
    page.drag(cx - 150, cy, cx + 150, cy + 40)
    turned = _check_drawn(page)
    assert np.abs(turned - second).mean() > 0.002


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    s = Server(tmp_path_factory.mktemp("viewer"), workers=0, env=ENV)
    s.wait_ready(headers=AUTH)
    yield s
    s.stop()


def test_viewer_route_and_object_helper(server: Server) -> None:
    r = httpx.get(server.url + "/viewer", timeout=30)  # the page is open, the API is not
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "three.js 0.187.0" in r.text and "<script src" not in r.text
    box = trimesh.creation.box((60.0, 50.0, 80.0))  # millimetres
    box.apply_translation([100.0, 0.0, 0.0])
    stl = box.export(file_type="stl")
    files = {"mesh": ("b.stl", stl)}
    r = httpx.post(server.url + "/viewer/object", files=files, timeout=60)
    assert r.status_code == 401
    r = httpx.post(
        server.url + "/viewer/object",
        files=files,
        data={"params": json.dumps({"units": "mm"})},
        headers=AUTH,
        timeout=60,
    )
    assert r.status_code == 200, r.text
    body = r.json()
    v = np.frombuffer(base64.b64decode(body["vertices"]), dtype="<f4").reshape(body["shape"])
    f = np.frombuffer(base64.b64decode(body["faces"]), dtype="<i4").reshape(body["faces_shape"])
    assert body["units"] == "m" and f.max() == len(v) - 1
    # the file's axes and origin, in metres
    assert np.allclose(v.min(0), [0.07, -0.025, -0.04], atol=1e-4)
    assert np.allclose(v.max(0), [0.13, 0.025, 0.04], atol=1e-4)
    bad = httpx.post(
        server.url + "/viewer/object",
        files={"mesh": ("b.stl", b"not a mesh")},
        headers=AUTH,
        timeout=30,
    )
    assert bad.status_code in (400, 422) and "code" in bad.json()


def test_viewer_upload_draws_the_answer(tmp_path: Path, server: Server, page: Page) -> None:
    mesh = _box(tmp_path / "box.stl")
    page.navigate(server.url + "/viewer")
    page.wait_for("window.fgViewer && fgViewer.state === 'ready'")
    page.wait_for("fgViewer.message.includes('API key')")  # /v1/ready said 401
    page.eval(
        f"const k = document.getElementById('fg-key'); k.value = '{KEY}';"
        " k.dispatchEvent(new Event('change'))"
    )
    page.wait_for("[...document.querySelectorAll('#fg-method option')].map(o => o.value)"
                  ".sort().join() === 'force-aware,heuristic-wrap'")  # fmt: skip
    # The service's default method is preselected; this test then asks for the fast one.
    assert page.eval("document.getElementById('fg-method').value") == "force-aware"
    page.eval("document.getElementById('fg-method').value = 'heuristic-wrap'")
    page.eval("document.getElementById('fg-n').value = '1'")
    page.set_file("#fg-file", mesh)
    page.eval("document.getElementById('fg-go').click()")
    _shown(page, timeout=120)
    assert page.eval("fgViewer.count") == 1
    assert "heuristic-wrap" in page.eval("fgViewer.message")
    _check_drawn(page, tmp_path / "viewer.png")


def test_view_command_refuses_bad_input(tmp_path: Path) -> None:
    from forcegrasp.service.viewer.page import build_page

    mesh = _box(tmp_path / "box.stl")
    out = tmp_path / "p.html"
    assert (
        main(["view", str(tmp_path / "nope.json"), "--object", str(mesh), "--out", str(out)]) == 2
    )
    (tmp_path / "g.json").write_text('{"grasps": []}')
    assert main(["view", str(tmp_path / "g.json"), "--object", str(mesh), "--out", str(out)]) == 1
    assert not out.exists()
    with pytest.raises(ValueError, match="lacks"):
        build_page({"hand": {}})
