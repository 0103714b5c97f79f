"""Grasp pictures: cameras, scene helpers, and the PNGs of ``forcegrasp render`` / ``generate
--render`` / the benchmark's contact sheet, checked on their pixels (hand and object colours where
the hand and the object are)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

pytest.importorskip("matplotlib")

from forcegrasp.cli import main  # noqa: E402
from forcegrasp.model.render import camera as cam  # noqa: E402
from forcegrasp.model.render import scene as sc  # noqa: E402


def _box_scene(gravity=(0.0, 0.0, -1.0)) -> sc.GraspScene:
    obj = trimesh.creation.box((0.06, 0.06, 0.1))
    hand = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    hand.apply_translation([0.07, 0.0, -0.02])
    return sc.GraspScene(
        hand_vertices=hand.vertices, hand_faces=hand.faces,
        object_vertices=obj.vertices, object_faces=obj.faces, gravity=np.asarray(gravity),
    )  # fmt: skip


@pytest.mark.parametrize("gravity", [(0, 0, -1), (1, 0, 0), (0.3, -0.2, 0.9)])
def test_cameras_are_right_handed_with_up_against_gravity(gravity) -> None:
    s = _box_scene(gravity)
    g = sc.unit(gravity)
    for v in cam.default_views(s):
        c = cam.camera(s, v)
        assert np.allclose(c @ c.T, np.eye(3), atol=1e-9)
        # screen x right, y up, depth into the screen: no mirror, so a right hand stays right
        assert np.allclose(np.cross(c[0], c[1]), -c[2])
        assert c[1] @ -g > 0  # gravity points down the screen
    front = cam.camera(s, cam.View(0.0, 0.0))
    towards_hand = s.hand_vertices.mean(0) - s.object_vertices.mean(0)
    assert front[2] @ towards_hand < 0  # azimuth 0 looks from the hand's side


def test_decimate_keeps_the_shape_with_fewer_faces() -> None:
    m = trimesh.creation.icosphere(subdivisions=6, radius=0.05)  # 81920 faces
    v, f = sc.decimate(m.vertices, m.faces, max_faces=5000)
    assert 500 < len(f) <= 5000
    assert np.abs(np.linalg.norm(v, axis=1) - 0.05).max() < 0.004
    v2, f2 = sc.decimate(m.vertices, m.faces, max_faces=10**6)
    assert len(f2) == len(m.faces)


def test_contacts_from_maps_keeps_contacts_and_loaded_points() -> None:
    pts = np.arange(12.0).reshape(4, 3)
    p, f = sc.contacts_from_maps(pts, [0.9, 0.1, 0.2, 0.6], [0.0, 0.0, 1.5, 2.0])
    assert p.tolist() == [pts[0].tolist(), pts[2].tolist(), pts[3].tolist()]
    assert f.tolist() == [0.0, 1.5, 2.0]
    # A generator's map: a trace of force everywhere is not a contact.
    p, f = sc.contacts_from_maps(pts, [0.9, 0.1, 0.2, 0.6], [0.08, 2e-6, 1e-5, 0.05])
    assert p.tolist() == [pts[0].tolist(), pts[3].tolist()]
    with pytest.raises(ValueError, match="lengths differ"):
        sc.contacts_from_maps(pts, [1.0], [1.0])


def test_contacts_by_proximity_finds_the_touching_side() -> None:
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    hand = np.array([[0.051, 0.0, 0.0], [0.049, 0.01, 0.0], [0.2, 0.0, 0.0], [0.0, 0.0, 0.3]])
    c = sc.contacts_by_proximity(hand, box.vertices, box.faces)
    assert sorted(c[:, 0].round(3).tolist()) == [0.049, 0.051]


def _pixels(path):
    from matplotlib.image import imread

    img = imread(str(path))[..., :3].astype(np.float64)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    skin = (r > 0.35) & (r - b > 0.12) & (r >= g) & (g - b > 0.04)
    blue = (b - r > 0.12) & (b > 0.3)
    return img, skin, blue


def test_generate_render_and_render_draw_hand_under_object(tmp_path) -> None:
    mesh = tmp_path / "box.stl"
    trimesh.creation.box((0.05, 0.05, 0.11)).export(mesh)
    out = tmp_path / "run"
    sheet = tmp_path / "sheet.png"
    argv = ["generate", str(mesh), "--n", "2", "--method", "heuristic-wrap", "--out", str(out)]
    assert main([*argv, "--render", str(sheet)]) == 0
    _, skin, blue = _pixels(sheet)
    assert skin.sum() > 2000 and blue.sum() > 2000

    png = tmp_path / "one.png"
    assert main(["render", str(out / "grasps.json"), "--object", str(mesh), "--out", str(png)]) == 0
    img, skin, blue = _pixels(png)
    h, w = skin.shape
    assert w > 2.5 * h  # three views side by side
    first = slice(0, w // 3)  # the hand-side view: heuristic-wrap holds the box from below
    ys_hand, _ = np.nonzero(skin[:, first])
    ys_obj, _ = np.nonzero(blue[:, first])
    assert len(ys_hand) > 1000 and len(ys_obj) > 1000
    assert np.median(ys_hand) > np.median(ys_obj)  # rows grow downwards: the hand is below

    assert main(["render", str(out / "grasps.json"), "--object", str(mesh), "--out",
                 str(png), "--grasp", "5"]) == 2  # fmt: skip
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"grasps": []}))
    assert main(["render", str(bad), "--object", str(mesh), "--out", str(png)]) == 1


def test_render_draws_force_colours_and_keypoints(tmp_path) -> None:
    from forcegrasp.model.render.draw import render_grasp

    s = _box_scene()
    s.contact_points = np.array([[0.03, 0.0, -0.02], [0.03, 0.01, 0.0]])
    s.contact_forces = np.array([0.2, 3.0])
    s.keypoint_points = np.array([[0.03, 0.0, 0.01]])
    s.keypoint_forces = np.array([2.5])
    s.keypoint_normals = np.array([[1.0, 0.0, 0.0]])
    path = render_grasp(s, tmp_path / "f.png", views=2)
    img, skin, blue = _pixels(path)
    assert skin.sum() > 1000 and blue.sum() > 1000
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    yellow = (r > 0.85) & (g > 0.8) & (b < 0.4)  # the top of the plasma colour bar / 3 N dot
    red_arrow = (r > 0.55) & (g < 0.2) & (b < 0.25)
    assert yellow.sum() > 50 and red_arrow.sum() > 20


def test_benchmark_contact_sheet(tmp_path) -> None:
    from forcegrasp.model.evaluate import benchmark as bm
    from forcegrasp.model.render.sheets import benchmark_contact_sheet, benchmark_scenes, pick_rows

    res = bm.run_benchmark(
        "heuristic-wrap", objects=["061_foam_brick"], rotations=2, metrics=("displacement",),
        progress=False,
    )  # fmt: skip
    res.write(tmp_path)
    sheet = benchmark_contact_sheet(tmp_path)
    assert sheet == tmp_path / "contact_sheet.png"
    _, skin, blue = _pixels(sheet)
    assert skin.sum() > 2000 and blue.sum() > 2000
    rows = [{"object": o, "hand_canonical": {"x": 1}} for o in "aabbbc"]
    assert [r["object"] for r in pick_rows(rows, 4)] == ["a", "b", "c", "a"]
    with pytest.raises(ValueError, match="is for hand 'mano'"):
        benchmark_scenes(
            [{"object": "x", "rotation": np.eye(3), "hand_canonical": {"model": "mano"}}]
        )


def test_scenes_of_a_millimetre_mesh_line_up_in_metres(tmp_path) -> None:
    from forcegrasp.model.render.load import load_scenes

    box = trimesh.creation.box((50.0, 60.0, 110.0))  # millimetres, off the origin
    box.apply_translation([200.0, 0.0, 30.0])
    mesh = tmp_path / "boxmm.stl"
    box.export(mesh)
    out = tmp_path / "run"
    argv = ["generate", str(mesh), "--n", "1", "--method", "heuristic-wrap", "--out", str(out)]
    assert main(argv) == 0
    (s,) = load_scenes(out / "grasps.json", mesh)
    lo, hi = s.object_vertices.min(0), s.object_vertices.max(0)
    assert np.allclose(lo, [0.175, -0.03, -0.025], atol=1e-4)
    assert np.allclose(hi, [0.225, 0.03, 0.085], atol=1e-4)
    centre = s.hand_vertices.mean(0)
    assert np.all(centre > lo - 0.05) and np.all(centre < hi + 0.05)  # the hand is at the box
    assert len(s.contact_points) > 5


def test_viewer_draws_the_contacts_that_the_renderer_draws() -> None:
    """The browser viewer filters a map's points by the same two numbers as ``contacts_from_maps``."""
    import re
    from pathlib import Path

    import forcegrasp.service.viewer as viewer_pkg

    js = (Path(viewer_pkg.__file__).parent / "static" / "viewer.js").read_text()
    for name in ("CONTACT_THRESHOLD", "FORCE_FLOOR_N"):
        m = re.search(rf"^const {name} = ([0-9.e-]+);", js, re.M)
        assert m is not None, name
        assert float(m.group(1)) == getattr(sc, name)
