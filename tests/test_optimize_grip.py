"""Grip terms and checks: pad opposition, tray poses, the squeeze, and the MuJoCo hold check.

Crafted geometry only (procedural boxes placed against posed hands): a pinch, where a thin box sits
between the thumb and index pads of the precision-pinch pre-shape, and a tray, where a box rests on
the upturned open palm.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from forcegrasp.model.hand.constants import FINGER_DISTAL_PART, FINGER_TIP_KEYPOINT
from forcegrasp.model.optimize import SynthConfig, preshape_pose
from forcegrasp.model.optimize.optimizer import pose_argument
from forcegrasp.model.optimize.preshapes import hand_frame


def _frame(a: np.ndarray) -> np.ndarray:
    """A rotation whose first column is the unit vector ``a``."""
    a = a / np.linalg.norm(a)
    h = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    b = np.cross(a, h)
    b /= np.linalg.norm(b)
    return np.stack([a, b, np.cross(a, b)], axis=1)


def _load(mesh: trimesh.Trimesh, gravity=(0.0, 0.0, -1.0)):
    from forcegrasp.model.objects import load_object

    return load_object(mesh, gravity=gravity)


def _pinch_scene(layer, across_m: float):
    """(hand output, box mesh): the opened precision pinch with a box ``across_m`` wide across the
    thumb-index axis, its end faces pressed 1 mm into the thumb and index distal parts."""
    out = layer(hand_pose=pose_argument(layer, preshape_pose(layer, "precision_pinch", 0.5)[None]))
    v = out.vertices[0].detach().double().numpy()
    j = out.joints[0].detach().double().numpy()
    t, i = j[FINGER_TIP_KEYPOINT["thumb"]], j[FINGER_TIP_KEYPOINT["index"]]
    a = (i - t) / np.linalg.norm(i - t)
    mid = 0.5 * (t + i)
    parts = out.parts.numpy()
    lo = float(((v[parts == FINGER_DISTAL_PART["thumb"]] - mid) @ a).max())
    hi = float(((v[parts == FINGER_DISTAL_PART["index"]] - mid) @ a).min())
    width = hi - lo + 0.002
    box = trimesh.creation.box(extents=(width, across_m, across_m))
    tf = np.eye(4)
    tf[:3, :3] = _frame(a)
    tf[:3, 3] = mid + a * 0.5 * (lo + hi)
    box.apply_transform(tf)
    # The object's canonical frame puts its centre of mass at the origin: shift the hand with it.
    centre = np.asarray(box.center_mass)
    box.apply_translation(-centre)
    hand = layer(
        hand_pose=pose_argument(layer, preshape_pose(layer, "precision_pinch", 0.5)[None]),
        transl=torch.tensor(-centre[None], dtype=torch.float32),
    )
    return hand, box


@pytest.fixture(scope="module")
def pinch(layer):
    """A 1.5 cm thin box between the pads (``_pinch_scene``)."""
    return _pinch_scene(layer, 0.015)


@pytest.fixture(scope="module")
def wide_pinch(layer):
    """A 6 cm wide box between the pads: the distal vertices nearest the other pad (up to 2.5 cm
    off the axis in the opened pinch) lie against its end faces. On the thin box the index touches
    a side face, at exactly 90 degrees to the thumb's end face, so an opposition verdict there
    rests on rounding."""
    return _pinch_scene(layer, 0.06)


@pytest.fixture(scope="module")
def tray(layer):
    """(hand output, box mesh): the flat hand palm up, a 6 cm box resting on the palm."""
    fr = hand_frame(layer)
    n = fr.palm_normal.double().numpy()
    f = fr.finger_dir.double().numpy()
    rot = np.stack([f, np.cross(n, f), n], axis=0)  # rows: hand axes -> world x, y, z
    from scipy.spatial.transform import Rotation

    go = torch.tensor(Rotation.from_matrix(rot).as_rotvec()[None], dtype=torch.float32)
    flat = pose_argument(layer, torch.zeros(1, 45))
    out = layer(global_orient=go, hand_pose=flat)
    v = out.vertices[0].detach().double().numpy()
    palm = v[out.parts.numpy() == 0]
    top = float(palm[:, 2].max())
    c = palm.mean(0)
    # Box centred over the palm, resting 0.5 mm into its top.
    shift = -np.array([c[0], c[1], top + 0.03 - 0.0005])
    hand = layer(
        global_orient=go, hand_pose=flat, transl=torch.tensor(shift[None], dtype=torch.float32)
    )
    return hand, trimesh.creation.box(extents=(0.06, 0.06, 0.06))


def test_humanlike_sees_pad_opposition_on_a_pinch_and_a_tray_on_the_palm(wide_pinch, tray):
    from forcegrasp.model.evaluate.humanlike import humanlike_score, shares

    hand, box = wide_pinch
    s = humanlike_score(hand.mesh(0), box)
    assert s.pad_opposition and FINGER_DISTAL_PART["index"] in s.opposing_pads
    hand_t, box_t = tray
    t = humanlike_score(hand_t.mesh(0), box_t)
    assert t.tray and t.palm_up_deg < 10.0 and t.palm_height_m < 0
    assert not t.pad_opposition
    # Seen with gravity along +z instead, the same hand is over the box: no tray.
    assert not humanlike_score(hand_t.mesh(0), box_t, up=(0.0, 0.0, -1.0)).tray
    assert shares([s, t]) == {"tray_pct": 50.0, "pad_opposition_pct": 50.0}


def test_opposition_term_and_ranking_check_tell_a_pinch_from_a_tray(pinch, tray):
    from forcegrasp.model.optimize import grip
    from forcegrasp.model.optimize import losses as L
    from forcegrasp.model.optimize.assess import is_tray, pads_oppose, soft_part_contacts

    mask = grip.opposition_masks(["precision_pinch"])
    results = {}
    for name, (hand, box) in {"pinch": pinch, "tray": tray}.items():
        obj = _load(box)
        v = hand.vertices.detach().float()
        sdf = obj.sdf(v)
        term, best = grip.opposition_term(
            obj, v, sdf, hand.parts, grip.opposition_masks(["tripod"]) | mask
        )
        pts = torch.as_tensor(obj.points, dtype=torch.float32)
        per_part, _ = L.part_distances(pts, v, hand.parts)
        _, cn, _, dmin = soft_part_contacts(
            per_part, pts, torch.as_tensor(obj.normals, dtype=torch.float32)
        )
        results[name] = (
            float(term[0]), float(best[0]),
            pads_oppose(dmin[0].numpy(), cn[0].double().numpy(), 0.005),
            is_tray(v[0], hand.joints[0], hand.parts, np.array([0.0, 0.0, -1.0])),
        )  # fmt: skip
    print(results)
    assert results["pinch"][1] > 0.8 and results["pinch"][0] == 0.0
    assert results["tray"][1] < 0.3 and results["tray"][0] > 0.4
    assert results["pinch"][2] and not results["tray"][2]
    assert results["tray"][3]


def test_squeeze_sinks_the_squeezing_parts_and_stays_under_the_cap(layer):
    from forcegrasp.model.optimize import grip
    from forcegrasp.model.optimize.candidates import make_candidates
    from forcegrasp.model.optimize.synthesize import optimise_candidates

    obj = _load(trimesh.creation.box(extents=(0.035, 0.06, 0.08)))
    pts = torch.as_tensor(obj.points, dtype=torch.float32)
    nrm = torch.as_tensor(obj.normals, dtype=torch.float32)
    depths = {}
    for target in (0.0, 0.002):
        # The squeeze alone: the antipode pull (on by default) also presses pads in, by up to
        # 1.5 mm here without any squeeze.
        cfg = SynthConfig(steps=80, squeeze_depth_m=target, squeeze_start=0.4, w_antipode=0.0)
        cands = make_candidates(obj, layer, 3, np.array([0, 0, 1.0]), cfg, np.random.default_rng(3))
        p = optimise_candidates(obj, layer, cands, np.array([0, 0, -1.0]), cfg, pts, nrm)
        with torch.no_grad():
            out = layer(
                global_orient=p["global_orient"],
                hand_pose=pose_argument(layer, p["hand_pose"]),
                transl=p["transl"],
            )
            sdf = obj.sdf(out.vertices)
        sq = grip.squeeze_parts([c.grasp_type for c in cands]) > 0
        in_sq = sq[:, out.parts]  # (B, V) vertex of a squeezing part
        depths[target] = (
            float(-sdf.min()),  # deepest vertex of any candidate
            float(-torch.where(in_sq, sdf, torch.full_like(sdf, 1.0)).min()),
            float(-torch.where(in_sq, torch.full_like(sdf, 1.0), sdf).min()),
        )
    assert depths[0.0][0] < 0.001  # no squeeze: touching only
    deepest, deepest_sq, deepest_other = depths[0.002]
    assert deepest_sq > 0.001  # the squeezing parts went in by more than 1 mm
    assert deepest <= SynthConfig().squeeze_cap_m + 0.0005  # never past the cap
    assert deepest_other < min(0.002, deepest_sq)  # the other parts are not pushed in


def test_hold_check_rejects_a_grasp_that_falls_and_reranks(tray, layer):
    from forcegrasp.model.optimize.hold_check import hold_test
    from forcegrasp.model.optimize.synthesize import hold_checked_order

    hand, box = tray
    obj = _load(box)
    parts = [p for p in obj.convex_parts() if len(p.vertices) >= 4]
    down = np.array([0.0, 0.0, -1.0])
    held = hold_test(hand.mesh(0), obj.mesh, parts, down, six=True)
    assert held.held and held.displacement_cm < 2.0
    assert held.six_run and held.six_held < 6  # gravity along +z lifts it off the palm
    away = layer(
        global_orient=hand.global_orient,
        hand_pose=pose_argument(layer, hand.hand_pose),
        transl=hand.transl + torch.tensor([[0.3, 0.0, 0.0]]),
    )
    fell = hold_test(away.mesh(0), obj.mesh, parts, down)
    assert not fell.held and fell.displacement_cm >= 2.0
    # Ranked first by its score, the hand that drops the object goes behind the one that holds.
    both = layer(
        global_orient=torch.cat([away.global_orient, hand.global_orient]),
        hand_pose=pose_argument(layer, torch.cat([away.hand_pose, hand.hand_pose])),
        transl=torch.cat([away.transl, hand.transl]),
    )
    recs = [
        {"energies": {"score": 0.0, "max_depth_mm": 0.0}},
        {"energies": {"score": 5.0, "max_depth_mm": 0.5}},
    ]
    cfg = SynthConfig(hold_check=True, hold_check_six=False)
    order = hold_checked_order(obj, both, recs, [0, 1], 1, down, cfg)
    assert order == [1, 0]
    assert recs[1]["energies"]["hold_held"] == 1.0 and recs[0]["energies"]["hold_held"] == 0.0
    assert recs[1]["energies"]["hold_long_held"] == -1.0  # not asked for
    # The longer hold runs only for a hand that held.
    order = hold_checked_order(obj, both, recs, [0, 1], 1, down, cfg.with_(hold_check_long_s=2.0))
    assert order == [1, 0]
    assert recs[1]["energies"]["hold_long_held"] in (0.0, 1.0)
    assert recs[0]["energies"]["hold_long_held"] == 0.0  # fell in the first second


def test_candidates_come_from_every_side_and_fit_the_local_size(layer):
    from forcegrasp.model.optimize.candidates import grasp_types_for_width, make_candidates
    from forcegrasp.model.optimize.config import v1_config
    from forcegrasp.model.optimize.preshapes import hand_frame

    assert set(grasp_types_for_width(0.02, 0.05)) <= {"precision_pinch", "tripod", "lateral_pinch"}
    assert "power_wrap" in grasp_types_for_width(0.02, 0.15)  # a thin long handle
    assert "precision_pinch" not in grasp_types_for_width(0.06, 0.1)
    obj = _load(trimesh.creation.box(extents=(0.04, 0.06, 0.12)))
    up = np.array([0.0, 0.0, 1.0])
    n_h = hand_frame(layer).palm_normal.double().numpy()

    def approach_cosines(cfg) -> np.ndarray:
        from scipy.spatial.transform import Rotation

        cands = make_candidates(obj, layer, 40, up, cfg, np.random.default_rng(0))
        rots = Rotation.from_rotvec(np.stack([c.global_orient.double().numpy() for c in cands]))
        return rots.apply(n_h) @ up  # palm normal = approach direction, against up

    new = approach_cosines(SynthConfig())
    assert (new < -0.5).any() and (np.abs(new) < 0.5).any() and (new > 0.85).any()
    old = approach_cosines(v1_config())
    assert (old > 0.1).all()  # the first synthesizer: from below or the side-below only


def test_antipode_term_is_near_zero_on_a_pinch_and_measures_a_pad_short_of_the_far_face(pinch):
    from forcegrasp.model.optimize import grip

    mask = grip.opposition_masks(["precision_pinch"])
    hand, box = pinch
    j = hand.joints[0].detach().double().numpy()
    axis = j[FINGER_TIP_KEYPOINT["index"]] - j[FINGER_TIP_KEYPOINT["thumb"]]
    axis /= np.linalg.norm(axis)
    # The same box, its index-side face moved 4 cm further out: the index pad is now 4 cm short
    # of the thumb pad's antipode.
    long_box = box.copy()
    far = (long_box.vertices - long_box.vertices.mean(0)) @ axis > 0.0
    long_box.vertices[far] += 0.04 * axis
    centre = np.asarray(long_box.center_mass)
    long_box.apply_translation(-centre)
    vals = {}
    for name, mesh, shift in (("pinch", box, np.zeros(3)), ("short", long_box, -centre)):
        obj = _load(mesh)
        v = (hand.vertices.detach() + torch.tensor(shift, dtype=torch.float32)).requires_grad_(True)
        term = grip.antipode_term(obj, v, obj.sdf(v), hand.parts, mask)
        term.sum().backward()
        assert v.grad is not None
        vals[name] = (float(term[0].detach()), float(v.grad.abs().sum()))
    assert vals["pinch"][0] < 1.0  # the index pad sits by the thumb pad's antipode (cm)
    # Short of the far face: centimetres (the least over both anchors), and a gradient.
    assert vals["short"][0] > vals["pinch"][0] + 1.5 and vals["short"][1] > 0.0


def test_antipode_modes_take_one_anchor_each_and_both_take_the_least(pinch):
    from forcegrasp.model.optimize import grip

    mask = grip.opposition_masks(["precision_pinch"])
    hand, box = pinch
    obj = _load(box)
    v = hand.vertices.detach()
    sdf = obj.sdf(v)
    val = {m: float(grip.antipode_term(obj, v, sdf, hand.parts, mask, mode=m)[0]) for m in
           ("both", "finger", "thumb")}  # fmt: skip
    assert val["both"] == min(val["finger"], val["thumb"])
    assert val["finger"] < 1.0  # the index pad sits by the thumb pad's antipode (cm)
    with pytest.raises(ValueError, match="unknown antipode mode"):
        grip.antipode_term(obj, v, sdf, hand.parts, mask, mode="palm")
