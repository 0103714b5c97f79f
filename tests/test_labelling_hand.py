"""Force labelling with the real (shipped) hand model: known physics, parameters and frames."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch
import trimesh

from forcegrasp.api import HandParams
from forcegrasp.model.hand import HandLayer
from forcegrasp.model.labelling import SearchConfig, label_grasp
from forcegrasp.model.labelling.batch import _init_worker, label_record
from forcegrasp.model.labelling.hand_scenes import hand_scene
from forcegrasp.model.objects import load_object

MG = 9.81
QUICK = SearchConfig(coarse_count=5, fine_count=3, n_steps=400)


@pytest.fixture(scope="module")
def layer() -> HandLayer:
    torch.manual_seed(0)
    return HandLayer.default()


@pytest.fixture(scope="module")
def sphere():
    return load_object(trimesh.creation.icosphere(3, radius=0.03))


def test_sphere_rests_on_the_open_upturned_palm(layer: HandLayer, sphere) -> None:
    sc = hand_scene(layer, sphere, "sphere/open-palm-up", closed=False)
    lab = label_grasp(sc.hand, sc.obj, search=QUICK)
    assert lab.stable and lab.displacement_m < 0.02
    assert 0 in {c.part for c in lab.contacts}  # the palm carries it
    # Held at rest: the hand's forces cancel gravity, and they push up.
    np.testing.assert_allclose(lab.total_force, [0.0, 0.0, MG], atol=0.1 * MG)
    assert all(c.frame[0][2] > 0 for c in lab.contacts if c.normal_force > 0.05 * MG)
    # Part ids are those of the hand vertices nearest each contact point.
    for c in lab.contacts:
        nearest = np.linalg.norm(sc.hand.vertices - c.point, axis=1).argmin()
        near_parts = set(
            sc.hand.parts[np.linalg.norm(sc.hand.vertices - c.point, axis=1) < 0.01].tolist()
        )
        assert c.part == sc.hand.parts[nearest] or c.part in near_parts


def test_closed_hand_holds_a_box_against_sideways_gravity(layer: HandLayer) -> None:
    box = load_object(trimesh.creation.box(extents=(0.05, 0.05, 0.05)))
    g = (MG, 0.0, 0.0)
    closed = hand_scene(layer, box, "box/closed-sideways", closed=True, gravity_mps2=g)
    lab = label_grasp(closed.hand, box, gravity_mps2=g, search=QUICK)
    assert lab.stable
    np.testing.assert_allclose(lab.total_force, [-MG, 0.0, 0.0], atol=0.1 * MG)
    assert len({c.part for c in lab.contacts}) >= 3  # palm and fingers
    # The open hand does not hold it: the box slides off the palm.
    opened = hand_scene(layer, box, "box/open-sideways", closed=False, gravity_mps2=g)
    assert not label_grasp(opened.hand, box, gravity_mps2=g, search=QUICK).stable


def test_mano_parameters_give_the_same_label_as_the_posed_mesh(layer: HandLayer, sphere) -> None:
    sc = hand_scene(layer, sphere, "sphere/closed-palm-up", closed=True)
    t = torch.as_tensor(sc.transform, dtype=torch.float32)
    go, tr = layer.transform_params(torch.zeros(1, 3), torch.zeros(1, 3), None, t)
    params = {"global_orient": go[0], "hand_pose": sc.hand_pose[0], "transl": tr[0]}
    a = label_grasp(params, sphere, search=QUICK, layer=layer)
    b = label_grasp(sc.hand, sphere, search=QUICK)
    assert a.stable == b.stable
    assert a.params["dampratio"] == pytest.approx(b.params["dampratio"])
    assert a.total_normal_force == pytest.approx(b.total_normal_force, rel=0.05)
    # The service's wire model works as well.
    wire = HandParams(
        model=layer.name,
        global_orient=go[0].tolist(),
        hand_pose=sc.hand_pose[0].tolist(),
        transl=tr[0].tolist(),
    )
    c = label_grasp(wire, sphere, search=QUICK, layer=layer)
    assert c.params["dampratio"] == pytest.approx(a.params["dampratio"])
    with pytest.raises(ValueError, match="does not match"):
        label_grasp(wire.model_copy(update={"model": "mano"}), sphere, search=QUICK, layer=layer)


def test_batch_record_with_mano_parameters_in_the_callers_frame(layer: HandLayer, tmp_path) -> None:
    # The object file is off-centre and its gravity is along the file's +y.
    mesh = trimesh.creation.box(extents=(0.05, 0.04, 0.045))
    mesh.apply_translation([0.2, -0.1, 0.05])
    mesh.export(tmp_path / "box.stl")
    obj = load_object(str(tmp_path / "box.stl"), gravity=(0.0, 1.0, 0.0))
    sc = hand_scene(layer, obj, "box/closed-palm-up", closed=True)
    caller = torch.as_tensor(obj.to_input @ sc.transform, dtype=torch.float32)
    go, tr = layer.transform_params(torch.zeros(1, 3), torch.zeros(1, 3), None, caller)
    rec: dict[str, Any] = {
        "id": "x",
        "object": "box.stl",
        "gravity": [0.0, 1.0, 0.0],
        "hand": {
            "global_orient": go[0].tolist(),
            "hand_pose": sc.hand_pose[0].tolist(),
            "transl": tr[0].tolist(),
            "model": layer.name,
        },
    }
    _init_worker(QUICK.to_dict(), None)
    res = label_record(rec, str(tmp_path))
    assert res["ok"], res.get("error")
    direct = label_grasp(sc.hand, obj, search=QUICK)
    assert res["label"]["stable"] == direct.stable
    total = sum(c["normal_force"] for c in res["label"]["contacts"])
    assert total == pytest.approx(direct.total_normal_force, rel=0.05)
    wrong = {**rec, "hand": {**rec["hand"], "model": "mano"}}
    bad = label_record(wrong, str(tmp_path))
    assert not bad["ok"] and "does not match" in bad["error"]
