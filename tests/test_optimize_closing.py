"""The closing stage: the hand's fingers closed in MuJoCo and the angles taken back as a pose
(``optimize.closing``, ``labelling.closing``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

pytest.importorskip("mujoco")

from forcegrasp.model.evaluate.penetration import signed_distance_m  # noqa: E402
from forcegrasp.model.hand import HandLayer  # noqa: E402
from forcegrasp.model.labelling.closing import (  # noqa: E402
    HandRig,
    build_closing_scene,
    part_poses,
)
from forcegrasp.model.objects import load_object  # noqa: E402
from forcegrasp.model.optimize.closing import (  # noqa: E402
    ClosingConfig,
    apply_hinges,
    close_hand,
    hinge_ranges,
    joint_transforms,
)
from forcegrasp.model.optimize.hold_check import hold_test  # noqa: E402
from forcegrasp.model.optimize.preshapes import hand_frame, preshape_pose  # noqa: E402


@pytest.fixture(scope="module")
def layer() -> HandLayer:
    return HandLayer.default()


def _bar_in_open_hand(layer: HandLayer, radius_m: float = 0.016, along_m: float = 0.035):
    """A bar across the flat hand's finger bases, 0.3 mm off the nearest hand vertex (touching,
    not squeezed). Returns (object, params, finger direction)."""
    fr = hand_frame(layer)
    n = fr.palm_normal.double().numpy()
    f = fr.finger_dir.double().numpy()
    s = np.cross(f, n)
    t = np.eye(4)
    t[:3, :3] = np.stack([n, f, s], 1)  # the bar's axis (z) across the palm
    mesh = trimesh.creation.cylinder(radius=radius_m, height=0.14)
    mesh.apply_transform(t)
    obj = load_object(mesh, gravity=(0.0, 0.0, -1.0), name="bar")
    pose = preshape_pose(layer, "power_wrap", scale=0.0)[None]
    base = -(fr.palm_centre.double().numpy() + along_m * f)

    def gap_mm(shift: float) -> float:
        tr = torch.tensor(base + shift * n).float()[None]
        v = layer(hand_pose=pose, transl=tr).vertices[0].double().numpy()
        return float(signed_distance_m(v, obj.mesh).min() * 1000.0)

    lo, hi = -0.08, 0.0  # bisection on the shift along the palm normal
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if gap_mm(mid) < 0.3 else (mid, hi)
    params = {
        "global_orient": torch.zeros(1, 3),
        "hand_pose": pose.float(),
        "transl": torch.tensor(base + lo * n).float()[None],
    }
    return obj, params, f


def _mesh(layer, params):
    from forcegrasp.model.optimize.optimizer import pose_argument

    with torch.no_grad():
        return layer(
            global_orient=params["global_orient"],
            hand_pose=pose_argument(layer, params["hand_pose"]),
            transl=params["transl"],
        ).mesh(0)


def _parts_touching(layer, mesh, obj, within_mm: float = 0.5) -> int:
    sd = signed_distance_m(mesh.vertices, obj.mesh) * 1000.0
    return int(sum(sd[mesh.parts == k].min() < within_mm for k in range(16)))


def test_closing_makes_a_touching_hand_hold_a_bar(layer):
    obj, params, finger_dir = _bar_in_open_hand(layer)
    before = _mesh(layer, params)
    closed = close_hand(params, obj, layer, ClosingConfig())
    assert closed.failed == [None]
    after = _mesh(layer, closed.params())
    # More parts touch, the closing scene's parts press (force > 0 at depth), no vertex past the cap.
    assert _parts_touching(layer, before, obj) <= 2
    assert _parts_touching(layer, after, obj) >= _parts_touching(layer, before, obj) + 3
    assert (closed.part_force_n[0] > 0).sum() >= 3
    depth_mm = -signed_distance_m(after.vertices, obj.mesh).min() * 1000.0
    assert 0.5 < depth_mm < 5.0
    # Under gravity towards the fingertips the open hand lets the bar go; the closed one holds it.
    parts = obj.convex_parts()
    assert not hold_test(before, obj.mesh, parts, finger_dir).held
    assert hold_test(after, obj.mesh, parts, finger_dir).held


def test_closing_is_deterministic_and_keeps_the_excluded_fingers(layer):
    obj, params, _ = _bar_in_open_hand(layer)
    cfg = ClosingConfig(fingers=("index", "middle"))
    a = close_hand(params, obj, layer, cfg)
    b = close_hand(params, obj, layer, cfg)
    assert np.array_equal(a.angles, b.angles)
    assert torch.equal(a.hand_pose, b.hand_pose)
    # Index (joints 1-3) and middle (4-6) closed; ring, pinky and thumb held at zero.
    assert a.angles[0, 1:7].max() > 0.2
    assert np.abs(a.angles[0, 7:]).max() < 2e-3
    ranges = hinge_ranges(layer, params["hand_pose"][0].double().numpy(), cfg)
    assert (a.angles[0, 1:] <= ranges[1:, 1] + 0.02).all()


def test_hinge_angles_round_trip_to_the_hand_layer(layer):
    """MuJoCo's part bodies at some hinge angles = the layer's joints at the pose taken back."""
    pose = preshape_pose(layer, "medium_wrap", scale=0.5)[None].float()
    go = torch.tensor([[0.3, -1.1, 0.7]])
    tr = torch.tensor([[0.02, -0.05, 0.08]])
    be = torch.zeros(1, layer.num_betas)
    with torch.no_grad():
        out = layer.posed(go, pose, be, tr)
        jpos, jrot = joint_transforms(layer, go, pose, be, tr)
    # The rig's joint positions are the layer's joints.
    assert torch.allclose(jpos[0], out.joints[0, :16], atol=1e-6)
    rig = HandRig(
        vertices=out.vertices[0].double().numpy(),
        parts=out.parts.numpy(),
        joint_pos=jpos[0].double().numpy(),
        joint_rot=jrot[0].double().numpy(),
        hinge_axis=layer.joint_frames[:, :, 0].double().numpy(),
        hinge_range=np.tile([0.0, 1.5], (16, 1)),
    )
    far = trimesh.creation.box((0.02, 0.02, 0.02))
    far.apply_translation((1.0, 0.0, 0.0))
    scene = build_closing_scene(rig, far, [far])
    angles = np.zeros((1, 16))
    angles[0, 1:] = np.linspace(0.1, 0.6, 15)
    with torch.no_grad():
        new_pose = apply_hinges(layer, pose, angles)
        new_pos, new_rot = joint_transforms(layer, go, new_pose, be, tr)
        new_out = layer.posed(go, new_pose, be, tr)
    mj = part_poses(scene, angles[0])
    w = layer.weights.numpy()
    checked = 0
    for j in range(1, 16):
        r_mj, p_mj = mj[j]
        assert np.allclose(p_mj, new_pos[0, j].numpy(), atol=1e-5), j
        assert np.allclose(r_mj, new_rot[0, j].numpy(), atol=1e-5), j
        # Vertices skinned (almost) only to joint j move rigidly with its body (0.2 mm: the
        # other joints' weights, under 1 %, blend in).
        rigid = np.flatnonzero(w[:, j] > 0.99)
        if len(rigid) < 5:
            continue
        local = (rig.vertices[rigid] - rig.joint_pos[j]) @ rig.joint_rot[j]
        carried = local @ r_mj.T + p_mj
        assert np.abs(carried - new_out.vertices[0, rigid].numpy()).max() < 2e-4, j
        checked += 1
    assert checked >= 7  # the distal parts, ring1, thumb2 (the others blend everywhere)


def test_synthesize_with_closing_closes_the_candidates(layer):
    from forcegrasp.model.optimize import SynthConfig, synthesize

    obj = load_object(trimesh.creation.box((0.05, 0.06, 0.08)), name="box")
    fast = SynthConfig(steps=30, candidates_per_grasp=2, batch_size=4)
    plain = synthesize(obj, 1, seed=3, config=fast, layer=layer, progress=False)
    closed = synthesize(obj, 1, seed=3, config=fast.with_(close=True), layer=layer, progress=False)
    assert plain.timings["close_s"] == 0.0 and closed.timings["close_s"] > 0.0
    # The same candidates, closed: the fingers flex further (never open), the pose changes.
    p0 = np.stack([g.hand_pose for g in plain.grasps])
    p1 = np.stack([g.hand_pose for g in closed.grasps])
    assert not np.allclose(p0, p1) or closed.grasps[0].grasp_type != plain.grasps[0].grasp_type


def test_initial_balance_tells_a_balanced_squeeze_from_a_one_sided_push():
    from forcegrasp.model.hand.types import HandMesh
    from forcegrasp.model.labelling.closing import initial_balance
    from forcegrasp.model.labelling.scene import build_scene, hold_test_params

    box = trimesh.creation.box((0.06, 0.06, 0.06))

    def plates(sides):  # 1 cm plates pressed 2 mm into the box's +-x faces, parts 1 and 2
        verts, parts = [], []
        for k, sgn in enumerate(sides):
            plate = trimesh.creation.box((0.01, 0.03, 0.03))
            plate.apply_translation((sgn * (0.03 + 0.005 - 0.002), 0.0, 0.0))
            verts.append(plate.vertices)
            parts.append(np.full(len(plate.vertices), k + 1))
        empty = np.zeros((0, 3), dtype=np.int64)
        return HandMesh(
            np.concatenate(verts), empty, empty, np.concatenate(parts), np.zeros((21, 3))
        )

    def balance(hand):
        sc = build_scene(hand, box, [box], (0, 0, 0), hold_test_params(), allow_weak_gravity=True)
        return initial_balance(sc)

    both, one = balance(plates((1, -1))), balance(plates((1,)))
    assert both.parts == 2 and one.parts == 1
    assert both.total_normal_n > 1.0 and one.total_normal_n > 1.0
    assert both.imbalance < 0.05 < 0.9 < one.imbalance
    assert one.net_force_n[0] < 0  # the plate on +x pushes the box towards -x


def test_object_inverse_undoes_the_objects_pose():
    from scipy.spatial.transform import Rotation

    from forcegrasp.model.optimize.closing import _object_inverse

    r = Rotation.from_rotvec([0.3, -0.8, 0.5])
    pos = np.array([0.01, -0.02, 0.005])
    x, y, z, w = r.as_quat()  # scipy: scalar last; MuJoCo's qpos: scalar first
    inv = _object_inverse(pos, np.array([w, x, y, z]))
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = r.as_matrix(), pos
    assert np.allclose(inv @ pose, np.eye(4), atol=1e-12)


def test_a_free_object_carries_the_hand_into_its_final_frame(layer):
    obj, params, _ = _bar_in_open_hand(layer)
    fixed = close_hand(params, obj, layer, ClosingConfig())
    free = close_hand(params, obj, layer, ClosingConfig(object_free=True, object_damping=1000.0))
    assert fixed.failed == free.failed == [None]
    assert torch.equal(fixed.transl, params["transl"])  # a fixed object: the hand stays put
    # Pushed by the fingers, the bar moved: the hand's rigid pose in the bar's frame changed.
    moved_mm = float((free.transl - params["transl"]).norm()) * 1000.0
    assert 0.05 < moved_mm < 20.0


def test_hold_test_runs_the_six_directions_for_their_own_duration(layer):
    obj, params, _ = _bar_in_open_hand(layer)
    hand = _mesh(layer, params)
    into_palm = -hand_frame(layer).palm_normal.double().numpy()
    parts = obj.convex_parts()
    # 10 ms under gravity into the palm: nothing can fall the 2 cm threshold so soon.
    short = hold_test(hand, obj.mesh, parts, into_palm, duration_s=0.01, six=True)
    full = hold_test(
        hand, obj.mesh, parts, into_palm, duration_s=0.01, six=True, six_duration_s=1.0
    )
    assert short.held and full.held
    assert short.displacement_cm == pytest.approx(full.displacement_cm)
    # The six directions take the request's duration unless given their own: in 1 s the bar
    # falls off the open palm under some of them.
    assert short.six_held == 6
    assert full.six_held < 6
