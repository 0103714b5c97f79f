"""Physically checked tests of the MuJoCo force labelling (crafted box hands with known answers)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import trimesh

from forcegrasp.model.hand.types import HandOutput
from forcegrasp.model.labelling import ForceLabel, SearchConfig, build_scene, crafted, label_grasp
from forcegrasp.model.labelling.readout import orthonormal_rows
from forcegrasp.model.labelling.search import best_candidate, coarse_grid, fine_grid
from forcegrasp.model.labelling.simulate import Rollouts, simulate

MG = 9.81  # 1 kg under standard gravity, newtons

# A short search for tests that only need a held object (the real one is tested too).
QUICK = SearchConfig(coarse_count=5, fine_count=3, n_steps=400)


def _friction_world(label: ForceLabel) -> np.ndarray:
    a = label.arrays()
    if not len(label.contacts):
        return np.zeros(3)
    return np.einsum("jk,jkd->d", a["friction"], a["frames"][:, 1:])


def _normal_world(label: ForceLabel) -> np.ndarray:
    a = label.arrays()
    return (a["normal_force"][:, None] * a["frames"][:, 0]).sum(axis=0)


@pytest.fixture(scope="module")
def palm_label() -> ForceLabel:
    sc = crafted.palm_under_box()
    return label_grasp(sc.hand, sc.obj)  # the authors' full search: 45 candidates x 1000 steps


def test_palm_carries_weight_with_normal_forces(palm_label: ForceLabel) -> None:
    lab = palm_label
    assert lab.stable
    assert lab.displacement_m < 0.01
    assert lab.params["candidates"] == 45
    assert lab.contacts, "the box rests on the palm"
    assert {c.part for c in lab.contacts} == {crafted.PALM}
    assert lab.total_normal_force == pytest.approx(MG, rel=0.10)
    # Normals point up (the palm pushes the box up), friction is negligible.
    for c in lab.contacts:
        assert c.frame[0] @ np.array([0.0, 0.0, 1.0]) > 0.99
    assert np.linalg.norm(_friction_world(lab)) < 0.02 * MG
    # Contact points lie on the cube's bottom face (z = -2.5 cm), within the 3 mm margin.
    pts = lab.arrays()["points"]
    assert np.all(np.abs(pts[:, 2] + 0.025) < 0.003)
    assert np.all(np.abs(pts[:, :2]) <= 0.025 + 1e-6)


def test_pinched_box_is_held_by_friction() -> None:
    sc = crafted.pinch_box()
    lab = label_grasp(sc.hand, sc.obj)
    assert lab.stable and lab.displacement_m < 0.02
    assert {c.part for c in lab.contacts} == {crafted.THUMB_TIP, crafted.INDEX_TIP}
    fric = _friction_world(lab)
    normal = _normal_world(lab)
    # Friction carries the weight; the normal forces are horizontal and cancel.
    assert fric[2] == pytest.approx(MG, rel=0.10)
    assert abs(normal[2]) < 0.02 * MG
    assert np.linalg.norm(normal) < 0.05 * lab.total_normal_force
    # Coulomb: each contact's friction within the cone (mu = 1), so the pads squeeze with >= m g.
    a = lab.arrays()
    assert np.all(np.linalg.norm(a["friction"], axis=1) <= a["normal_force"] * 1.0 + 1e-6)
    assert lab.total_normal_force >= MG * 0.9
    # The thumb pad is on -x and pushes towards +x; the index pad the other way.
    for c in lab.contacts:
        side = -1.0 if c.part == crafted.THUMB_TIP else 1.0
        assert np.sign(c.point[0]) == side
        assert c.frame[0][0] * side < -0.99


def test_far_hand_gives_no_contacts_and_is_unstable() -> None:
    sc = crafted.far_hand()
    lab = label_grasp(sc.hand, sc.obj, search=QUICK)
    assert lab.contacts == []
    assert not lab.stable
    assert lab.displacement_m > 0.05
    assert lab.weight == pytest.approx(0.05 / lab.displacement_m)
    # Free fall passes 1 cm after sqrt(2 * 0.01 / 9.81) = 45 ms: the label frame lies before.
    assert lab.label_step <= 46


def test_rerun_gives_the_same_label() -> None:
    sc = crafted.pinch_box(size_m=0.05, squeeze_m=0.0)
    a = label_grasp(sc.hand, sc.obj, search=QUICK, seed=3).to_dict()
    b = label_grasp(sc.hand, sc.obj, search=QUICK, seed=3).to_dict()
    a["params"].pop("seconds")
    b["params"].pop("seconds")
    assert a == b


def test_json_round_trip(palm_label: ForceLabel) -> None:
    text = json.dumps(palm_label.to_dict())
    back = ForceLabel.from_dict(json.loads(text))
    assert back.to_dict() == palm_label.to_dict()
    assert back.contacts[0].frame.shape == (3, 3)
    assert back.contacts[0].friction.shape == (2,)


def test_frames_are_orthonormal_and_right_handed(palm_label: ForceLabel) -> None:
    for c in palm_label.contacts:
        np.testing.assert_allclose(c.frame @ c.frame.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(c.frame) == pytest.approx(1.0, abs=1e-9)
    # A skewed, unnormalised frame (the authors' friction-pyramid tangents) is repaired.
    f = orthonormal_rows(np.array([[0.0, 0.0, 2.0], [3.0, 0.1, 0.2], [0.0, 5.0, 0.0]]))
    np.testing.assert_allclose(f @ f.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(f[0], [0, 0, 1])
    assert np.linalg.det(f) == pytest.approx(1.0)


def test_part_table_follows_geometry_for_all_16_parts() -> None:
    # One box per part, part k centred at x = 3 k cm: each hand geom must sit where its part is.
    boxes = [(k, (0.01, 0.01, 0.01), (0.03 * k, 0.2, 0.0)) for k in range(16)]
    hand = crafted.box_hand(boxes)
    sc = crafted.palm_under_box()
    scene = build_scene(hand, sc.obj.mesh, sc.obj.convex_parts())
    import mujoco

    d = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, d)
    assert sorted(scene.geom_part.values()) == list(range(16))
    for gid, part in scene.geom_part.items():
        np.testing.assert_allclose(d.geom_xpos[gid], [0.03 * part, 0.2, 0.0], atol=1e-6)


def test_ring_and_little_finger_ids_are_not_swapped() -> None:
    # Ring (MANO part 10, ring1) on -x, little (part 7, pinky1) on +x: the authors' code swapped
    # these two ids between geoms and parts.
    ring, little = 10, 7
    sc = crafted.pinch_box(parts=(ring, little))
    lab = label_grasp(sc.hand, sc.obj, search=QUICK)
    assert {c.part for c in lab.contacts} == {ring, little}
    for c in lab.contacts:
        assert (c.point[0] < 0) == (c.part == ring)


def test_object_in_several_convex_pieces_keeps_1kg() -> None:
    box = trimesh.creation.box(extents=(0.06, 0.04, 0.04))
    halves = [
        trimesh.creation.box(
            extents=(0.03, 0.04, 0.04),
            transform=trimesh.transformations.translation_matrix([s * 0.015, 0, 0]),
        )
        for s in (-1, 1)
    ]
    obj = crafted.convex_object(box, pieces=halves)
    hand = crafted.box_hand([(0, (0.1, 0.1, 0.02), (0.0, 0.0, -0.02 - 0.001 - 0.01))])
    lab = label_grasp(hand, obj, search=QUICK)
    assert lab.params["object_geoms"] == 2
    assert lab.stable
    assert lab.total_normal_force == pytest.approx(MG, rel=0.10)
    # Both pieces touch the palm.
    xs = lab.arrays()["points"][:, 0]
    assert xs.min() < -0.01 and xs.max() > 0.01


def test_gravity_is_taken_as_given() -> None:
    sc = crafted.palm_under_box()
    up = label_grasp(sc.hand, sc.obj, gravity_mps2=(0.0, 0.0, 9.81), search=QUICK)
    assert not up.stable  # the box falls away from the palm, upwards
    # Sideways gravity along +x against the vertical palm of side_palm_box: held by the palm.
    side = crafted.side_palm_box()
    held = label_grasp(side.hand, side.obj, gravity_mps2=(9.81, 0.0, 0.0), search=QUICK)
    assert held.stable
    assert held.total_normal_force == pytest.approx(MG, rel=0.10)


def test_fixed_mode_runs_one_candidate() -> None:
    sc = crafted.palm_under_box()
    lab = label_grasp(sc.hand, sc.obj, search=SearchConfig(mode="fixed", fixed_dampratio=1.0))
    assert lab.params["candidates"] == 1
    assert lab.params["dampratio"] == 1.0
    assert lab.stable


def test_grids_follow_the_protocol() -> None:
    c = coarse_grid(SearchConfig())
    assert len(c) == 20
    np.testing.assert_allclose([c[0], c[-1]], [np.exp(-3), np.exp(3)])
    f = fine_grid(c, 7, 25)
    assert len(f) == 25
    np.testing.assert_allclose([f[0], f[-1]], [c[6], c[8]])
    np.testing.assert_allclose(np.diff(f), np.diff(f)[0])  # linear spacing
    # At the ends of the grid the fine stage reaches past it: 0.1x below, 1.2x above.
    np.testing.assert_allclose(fine_grid(c, 0, 5)[[0, -1]], [0.1 * c[0], c[1]])
    np.testing.assert_allclose(fine_grid(c, 19, 5)[[0, -1]], [c[18], 1.2 * c[19]])


def test_ranking_puts_stopped_candidates_last() -> None:
    k, t = 3, 10
    disp = np.zeros((k, t + 1))
    disp[0, -1] = 0.04
    disp[1, 4] = 0.06  # stopped after 4 steps with less "final" displacement than it would have
    disp[2, -1] = 0.01
    r = Rollouts(
        dampratios=np.array([1.0, 2.0, 3.0]),
        states=np.zeros((k, t + 1, 1)),
        n_steps_run=np.array([t, 4, t]),
        displacement_m=disp,
        stopped=np.array([False, True, False]),
    )
    assert best_candidate(r) == 2


def test_early_stop_does_not_change_a_held_label() -> None:
    sc = crafted.palm_under_box()  # stiff contacts (ratio e^-3) throw the box off the palm
    cfg = SearchConfig(coarse_count=8, fine_count=4, n_steps=500)
    a = label_grasp(sc.hand, sc.obj, search=cfg)
    b = label_grasp(sc.hand, sc.obj, search=SearchConfig(**{**cfg.to_dict(), "early_stop_m": 0.05}))
    assert a.stable and b.stable
    assert a.params["dampratio"] == pytest.approx(b.params["dampratio"])
    assert b.params["steps_simulated"] < a.params["steps_simulated"]  # bouncy candidates stopped
    assert a.displacement_m == pytest.approx(b.displacement_m, abs=1e-4)


def test_simulate_pads_stopped_candidates() -> None:
    sc = crafted.far_hand()
    scene = build_scene(sc.hand, sc.obj.mesh, sc.obj.convex_parts())
    r = simulate(scene, np.array([1.0]), n_steps=300, early_stop_m=0.05, chunk_steps=20)
    assert r.stopped[0] and r.n_steps_run[0] < 300
    # Free fall with damping 1: 5 cm is passed after about 0.1 s.
    assert 0.09 <= r.n_steps_run[0] / 1000 <= 0.14
    np.testing.assert_array_equal(r.states[0, r.n_steps_run[0]], r.states[0, -1])


def test_contacts_use_the_protocols_parameters() -> None:
    import mujoco

    sc = crafted.palm_under_box(gap_m=0.0025)  # inside the 3 mm margin, not touching
    scene = build_scene(sc.hand, sc.obj.mesh, sc.obj.convex_parts())
    m = scene.model
    m.geom_solref[:, 1] = 0.37
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.ncon > 0
    for c in d.contact[: d.ncon]:
        assert c.includemargin == pytest.approx(0.003)
        np.testing.assert_allclose(c.solref, [0.02, 0.37])
        np.testing.assert_allclose(c.solimp, [0.7, 0.95, 0.006, 0.5, 2.0])
        np.testing.assert_allclose(c.friction[:3], [1.0, 1.0, 0.5])
    assert m.opt.timestep == pytest.approx(0.001)
    assert m.body_mass[scene.object_body] == pytest.approx(1.0)
    assert m.dof_damping[scene.object_qvel_adr : scene.object_qvel_adr + 6] == pytest.approx(1.0)
    # A 5 cm cube of 1 kg: I = m a^2 / 6 about every axis.
    np.testing.assert_allclose(m.body_inertia[scene.object_body], 0.05**2 / 6, rtol=1e-6)
    # The contact is outside the surface by 2.5 mm yet pushes: MuJoCo's soft margin layer.
    lab = label_grasp(sc.hand, sc.obj, search=QUICK)
    assert lab.stable and lab.total_normal_force == pytest.approx(MG, rel=0.10)


def test_bad_inputs_raise_clear_errors() -> None:
    sc = crafted.palm_under_box()
    bad = crafted.box_hand([(0, (0.1, 0.1, 0.02), (0.0, 0.0, -0.04))])
    bad.vertices[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        label_grasp(bad, sc.obj, search=QUICK)
    with pytest.raises(ValueError, match="gravity"):
        label_grasp(sc.hand, sc.obj, gravity_mps2=(0.0, -9.81), search=QUICK)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="HandMesh"):
        label_grasp("a hand", sc.obj, search=QUICK)
    v = torch.zeros(2, 8, 3)
    two = HandOutput(
        vertices=v,
        joints=torch.zeros(2, 21, 3),
        global_orient=torch.zeros(2, 3),
        hand_pose=torch.zeros(2, 45),
        betas=torch.zeros(2, 10),
        transl=torch.zeros(2, 3),
        faces=torch.zeros(0, 3, dtype=torch.long),
        faces_sealed=torch.zeros(0, 3, dtype=torch.long),
        parts=torch.zeros(8, dtype=torch.long),
    )
    with pytest.raises(ValueError, match="batch 2"):
        label_grasp(two, sc.obj, search=QUICK)
    with pytest.raises(ValueError, match="mode"):
        SearchConfig(mode="grid")  # type: ignore[arg-type]


def test_hand_output_of_batch_one_is_accepted() -> None:
    sc = crafted.palm_under_box()
    h = sc.hand
    out = HandOutput(
        vertices=torch.as_tensor(h.vertices)[None],
        joints=torch.zeros(1, 21, 3),
        global_orient=torch.zeros(1, 3),
        hand_pose=torch.zeros(1, 45),
        betas=torch.zeros(1, 10),
        transl=torch.zeros(1, 3),
        faces=torch.as_tensor(h.faces),
        faces_sealed=torch.as_tensor(h.faces_sealed),
        parts=torch.as_tensor(h.parts),
    )
    a = label_grasp(out, sc.obj, search=QUICK)
    b = label_grasp(h, sc.obj, search=QUICK)
    assert a.params["dampratio"] == b.params["dampratio"]
    assert a.total_normal_force == pytest.approx(b.total_normal_force, rel=1e-6)


def test_force_map_spreads_the_palm_support_onto_the_bottom_face(palm_label: ForceLabel) -> None:
    sc = crafted.palm_under_box()
    f = palm_label.force_map(sc.obj, sc.hand)
    assert f.shape == (len(sc.obj.points),)
    assert np.all(f >= 0)
    loaded = f > 0
    assert loaded.sum() > 20
    # Only points of the bottom face (outward normal -z) carry force, and all of m g is kept.
    assert np.all(sc.obj.normals[loaded][:, 2] < -0.99)
    assert f.sum() == pytest.approx(palm_label.total_normal_force, rel=1e-6)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # trimesh on the flat piece
def test_degenerate_object_pieces_are_left_out() -> None:
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    flat = trimesh.Trimesh(
        vertices=np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0.01, 0.01, 0]], float),
        faces=np.array([[0, 1, 2], [1, 3, 2]]),
    )
    obj = crafted.convex_object(box, pieces=[box, flat])
    sc = crafted.palm_under_box()
    scene = build_scene(sc.hand, obj.mesh, obj.convex_parts())
    assert len(scene.object_geoms) == 1
    with pytest.raises(ValueError, match="no convex piece"):
        build_scene(sc.hand, obj.mesh, [flat])
