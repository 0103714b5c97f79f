"""``forcegrasp object``: report on a real file, JSON output, error exit codes."""

from __future__ import annotations

import json

import pytest

from forcegrasp.cli import main
from forcegrasp.model.objects.primitives import make_shape


@pytest.fixture()
def mm_box(tmp_path, monkeypatch):
    monkeypatch.setenv("FORCEGRASP_DATA_DIR", str(tmp_path / "data"))
    mesh = make_shape("box", extents=(0.08, 0.05, 0.03))
    mesh.apply_scale(1000.0)  # millimetres
    path = tmp_path / "box_mm.stl"
    mesh.export(path)
    return path


def test_json_report(mm_box, capsys) -> None:
    rc = main(["object", str(mm_box), "--json", "--gravity", "1,0,0"])
    out = capsys.readouterr().out
    assert rc == 0
    r = json.loads(out)  # nothing but the JSON on stdout (V-HACD is silenced)
    assert r["units_detected"] == "mm" and r["scale_to_metres"] == pytest.approx(1e-3)
    assert sorted(r["oriented_extents_m"]) == pytest.approx([0.03, 0.05, 0.08])
    assert r["watertight"] is True and r["faces"] == 12
    assert r["mass"]["volume_m3"] == pytest.approx(0.08 * 0.05 * 0.03)
    assert r["gravity_input"] == [1.0, 0.0, 0.0]
    assert r["convex_parts"] >= 1 and r["timing"]["load_s"] > 0


def test_text_report(mm_box, capsys) -> None:
    assert main(["object", str(mm_box), "--no-decompose"]) == 0
    out = capsys.readouterr().out
    assert "units        mm" in out and "8.0 x 5.0 x 3.0 cm oriented box" in out


def test_errors_exit_1_with_the_code(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"\0" * 80 + (10**9).to_bytes(4, "little"))
    assert main(["object", str(bad), "--json"]) == 1
    captured = capsys.readouterr()
    # 84 bytes whose header claims 1e9 triangles: not an STL (not a large one)
    assert json.loads(captured.out)["error"]["code"] == "corrupt_mesh"
    assert "corrupt_mesh" in captured.err
    assert main(["object", str(tmp_path / "missing.obj")]) == 2  # a missing input: 2, as everywhere
    with pytest.raises(SystemExit):
        main(["object", str(bad), "--gravity", "1,2"])
