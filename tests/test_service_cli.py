"""``forcegrasp generate``: grasps.json is the API's response and the PLYs are the same hands, under
one units rule: metres, in the mesh file's frame (stated in ``--help`` and in the JSON)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import trimesh

from forcegrasp import api
from forcegrasp.cli import main


def test_generate_writes_the_api_json_and_plys_in_metres(tmp_path: Path, capsys: object) -> None:
    mesh = trimesh.creation.cylinder(radius=35.0, height=120.0, sections=32)  # millimetres
    mesh.apply_translation([500.0, -200.0, 40.0])
    path = tmp_path / "cyl_mm.stl"
    mesh.export(path)
    out = tmp_path / "out"
    rc = main([
        "generate", str(path), "--n", "2", "--gravity", "0,0,-1", "--seed", "0",
        "--method", "heuristic-wrap", "--out", str(out),
    ])  # fmt: skip
    assert rc == 0
    err = capsys.readouterr().err  # type: ignore[attr-defined]
    assert "heuristic-wrap" in err and "100%" in err  # the progress bar, on stderr
    body = api.GenerateResponse.model_validate_json((out / "grasps.json").read_text())
    assert body.object.units_detected == "mm" and body.object.scale_applied == 0.001
    assert json.loads((out / "grasps.json").read_text())["units"] == "m"
    mesh_m = trimesh.Trimesh(mesh.vertices * 0.001, mesh.faces)
    assert len(body.grasps) == 2 and body.method == "heuristic-wrap"
    for i, g in enumerate(body.grasps):
        hand = trimesh.load(out / f"grasp_{i:03d}.ply", process=False)
        v = np.asarray(hand.vertices)
        # the PLY is in metres on the file's axes and touches the cylinder (within 5 mm of it)
        assert 0.08 < float(np.ptp(v, axis=0).max()) < 0.3  # a hand, in metres (not 100 m)
        d = trimesh.proximity.signed_distance(mesh_m, v[::10])
        assert float(np.max(d)) > -0.005  # some vertex within 5 mm of the surface (or inside)
        # the JSON joints are the same hand, same units
        assert float(np.linalg.norm(v - np.asarray(g.joints[0]), axis=1).min()) < 0.04
    # what `forcegrasp evaluate` reads
    from forcegrasp.model.evaluate.grasp_files import read_grasps

    hands, gravity = read_grasps(out / "grasps.json")
    assert len(hands) == 2 and np.allclose(gravity, [0, 0, -1])
    assert (
        json.loads((out / "grasps.json").read_text())["grasps"][0]["hand"]["model"]
        == "anny-open-right"
    )


def test_generate_refuses_bad_input(tmp_path: Path) -> None:
    assert main(["generate", str(tmp_path / "missing.stl"), "--out", str(tmp_path)]) == 2
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"\0" * 80 + (1000).to_bytes(4, "little"))
    assert main(["generate", str(bad), "--method", "heuristic-wrap", "--out", str(tmp_path)]) == 1
    assert main(["generate", str(bad), "--n", "0", "--out", str(tmp_path)]) == 2


def test_generate_progress_bar_can_be_turned_off(tmp_path: Path, capsys: object) -> None:
    path = tmp_path / "box.stl"
    trimesh.creation.box(extents=(0.05, 0.05, 0.1)).export(path)
    rc = main([
        "generate", str(path), "--n", "1", "--method", "heuristic-wrap", "--no-progress",
        "--out", str(tmp_path / "out"),
    ])  # fmt: skip
    assert rc == 0 and "%|" not in capsys.readouterr().err  # type: ignore[attr-defined]
