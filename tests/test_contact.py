"""Contact likelihood (ContactOpt capsule distance), nearest part, force spreading, contact maps."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from forcegrasp.model.contact import (
    ContactMaps,
    PointContact,
    capsule_distance,
    contact_likelihood,
    contact_maps,
    nearest_part,
    spread_forces,
    spread_forces_detailed,
)
from forcegrasp.model.hand.types import HandMesh

MM = 1e-3


def _c(obj: list[list[float]], hand: list[list[float]], normals: list[list[float]] | None) -> float:
    t = torch.tensor
    n = None if normals is None else t(normals, dtype=torch.float64)
    return float(contact_likelihood(t(obj, dtype=torch.float64), t(hand, dtype=torch.float64), n))


# --------------------------------------------------------------------------------------------
# Contact likelihood
# --------------------------------------------------------------------------------------------


def test_capsule_distance_values_known_by_hand() -> None:
    o, up = [[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]]
    # The capsule axis runs from +0.5 mm to -1.5 mm along the normal, radius 1 mm.
    assert _c(o, [[0, 0, 1.5 * MM]], up) == pytest.approx(1.0)  # on the capsule's top
    assert _c(o, [[0, 0, 2.5 * MM]], up) == pytest.approx(0.5)  # 2 mm above the axis end
    assert _c(o, [[0, 0, 4.5 * MM]], up) == pytest.approx(0.25)
    assert _c(o, [[4 * MM, 0, 0]], up) == pytest.approx(0.25)  # 4 mm beside the axis
    assert _c(o, [[9 * MM, 0, -1 * MM]], up) == pytest.approx(1 / 9)  # beside the axis, inside
    assert _c(o, [[0, 0, -3 * MM]], up) == pytest.approx(1 / 1.5)  # 1.5 mm below the bottom end
    assert _c(o, [[0, 0, -1 * MM]], up) == pytest.approx(1.0)  # on the axis, inside the object
    # Without normals the capsule collapses to the point: distance / 1 mm.
    assert _c(o, [[0, 0, 2.5 * MM]], None) == pytest.approx(0.4)


def test_nearest_vertex_is_picked_by_euclidean_distance() -> None:
    # Vertex A is nearer in space (3 mm, beside); B is 3.2 mm straight out along the normal,
    # so B would have the smaller capsule distance (2.7 mm). The paper pairs the nearest vertex.
    hand = [[3 * MM, 0, 0], [0, 0, 3.2 * MM]]
    c = _c([[0, 0, 0]], hand, [[0, 0, 1]])
    assert c == pytest.approx(1 / 3)


def test_likelihood_batched_matches_per_grasp() -> None:
    rng = np.random.default_rng(0)
    pts = torch.as_tensor(rng.normal(size=(3, 50, 3)) * 0.02)
    nrm = torch.nn.functional.normalize(torch.as_tensor(rng.normal(size=(3, 50, 3))), dim=-1)
    hand = torch.as_tensor(rng.normal(size=(3, 40, 3)) * 0.02)
    batched = contact_likelihood(pts, hand, nrm)
    assert batched.shape == (3, 50)
    for b in range(3):
        torch.testing.assert_close(batched[b], contact_likelihood(pts[b], hand[b], nrm[b]))
    # One object against a batch of hands broadcasts.
    shared = contact_likelihood(pts[0], hand, nrm[0])
    torch.testing.assert_close(shared[1], contact_likelihood(pts[0], hand[1], nrm[0]))
    assert ((batched >= 0) & (batched <= 1)).all()


def test_likelihood_is_differentiable_and_flat_in_full_contact() -> None:
    obj = torch.tensor([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]], dtype=torch.float64)
    nrm = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    # Vertex 0 right on object point 0's axis (C = 1); vertex 1 5 mm above point 1.
    hand = torch.tensor([[0.0, 0.0, 0.0], [0.1, 0.0, 5.5 * MM]], dtype=torch.float64)
    hand.requires_grad_(True)
    c = contact_likelihood(obj, hand, nrm)
    c.sum().backward()
    assert hand.grad is not None and torch.isfinite(hand.grad).all()
    assert torch.equal(hand.grad[0], torch.zeros(3, dtype=torch.float64))
    # Moving the far vertex down (towards the object) raises its contact.
    assert float(hand.grad[1, 2]) < 0
    torch.testing.assert_close(
        capsule_distance(obj[1], nrm[1], hand[1].detach()), torch.tensor(5.0, dtype=torch.float64)
    )


def test_nearest_part() -> None:
    obj = np.array([[0.0, 0, 0], [0.05, 0, 0], [0.1, 0, 0]])
    hand = np.array([[0.0, 0, 0.01], [0.1, 0, 0.01], [0.2, 0, 0]])
    parts = np.array([3, 15, 0])
    np.testing.assert_array_equal(nearest_part(obj, hand, parts).numpy(), [3, 3, 15])
    with pytest.raises(ValueError, match="one id per vertex"):
        nearest_part(obj, hand, parts[:2])


# --------------------------------------------------------------------------------------------
# Spreading point-contact labels
# --------------------------------------------------------------------------------------------


def _plate(thickness: float = 0.004, n: int = 11) -> tuple[np.ndarray, np.ndarray]:
    """Both faces of a 5 cm square plate: a grid on top (normal +z) and one on the bottom (-z)."""
    g = np.linspace(-0.025, 0.025, n)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    top = np.c_[xy, np.full(len(xy), thickness / 2)]
    bot = np.c_[xy, np.full(len(xy), -thickness / 2)]
    pts = np.r_[top, bot]
    nrm = np.r_[np.tile([0, 0, 1.0], (len(xy), 1)), np.tile([0, 0, -1.0], (len(xy), 1))]
    return pts, nrm


class _LabelContact:
    """Shaped like ``forcegrasp.model.labelling.types.Contact`` (frame row 0 = push direction)."""

    def __init__(self, point: list[float], push: list[float], force: float, part: int) -> None:
        n = np.asarray(push, dtype=np.float64)
        t1 = np.cross(n, [1.0, 0, 0]) if abs(n[0]) < 0.9 else np.cross(n, [0, 1.0, 0])
        t1 /= np.linalg.norm(t1)
        self.point = np.asarray(point, dtype=np.float64)
        self.frame = np.stack([n, t1, np.cross(n, t1)])
        self.normal_force = force
        self.friction = np.zeros(2)
        self.part = part


def test_spread_forces_affinity_sets() -> None:
    pts, nrm = _plate()
    top = nrm[:, 2] > 0
    # A finger pad (part 3) pressing down on the top near x = -1.5 cm, the thumb (part 15) on the
    # top near x = +1.5 cm. Every point within the plate is "in contact" (C = 1) for this test;
    # parts split at x = 0.
    contact = np.ones(len(pts))
    part = np.where(pts[:, 0] < 0, 3, 15)
    contacts = [
        _LabelContact([-0.015, 0, 0.002], [0, 0, -1], 4.0, 3),
        _LabelContact([0.015, 0, 0.002], [0, 0, -1], 2.0, 15),
    ]
    sp = spread_forces_detailed(pts, nrm, contact, part, contacts)
    f = sp.force
    # The bottom face does not face a push from above: it gets nothing.
    assert (f[~top] == 0).all()
    a0 = top & (part == 3)
    a1 = top & (part == 15)
    np.testing.assert_array_equal(sp.affinity_size, [a0.sum(), a1.sum()])
    np.testing.assert_allclose(f[a0], 4.0 / a0.sum())
    np.testing.assert_allclose(f[a1], 2.0 / a1.sum())
    assert f.sum() == pytest.approx(6.0)
    assert sp.dropped_force == 0.0


def test_spread_forces_respects_the_threshold_and_the_nearest_label() -> None:
    pts, nrm = _plate()
    top = nrm[:, 2] > 0
    contact = np.where(np.abs(pts[:, 0]) < 0.012, 0.5, 0.05)  # a band of contact around x = 0
    part = np.full(len(pts), 6)
    contacts = [
        PointContact(np.array([-0.01, 0, 0.002]), 1.0, 6, np.array([0, 0, -1.0])),
        (np.array([0.01, 0, 0.002]), 3.0, 6, np.array([0, 0, -1.0])),
    ]
    sp = spread_forces_detailed(pts, nrm, contact, part, contacts)
    valid = top & (contact > 0.11)
    assert (sp.force[~valid] == 0).all()
    # Each valid point belongs to the nearer of the two labels.
    nearer = np.where(pts[:, 0] < 0, 0, 1)
    tie = np.isclose(pts[:, 0], 0.0)
    np.testing.assert_array_equal(sp.assignment[valid & ~tie], nearer[valid & ~tie])
    assert sp.force.sum() == pytest.approx(4.0)


@pytest.mark.parametrize("tilt", [0.0, -3.9e-17, 3.9e-17])
def test_a_face_at_right_angles_to_the_push_gets_no_force_whatever_the_rounding(
    tilt: float,
) -> None:
    """A palm pushes up on a box's bottom face: the side face above it, at right angles to the
    push, must stay unloaded. At a cosine of 0 that was decided by a rounding-level tilt of the
    contact frame (MuJoCo gives -3.9e-17 on one machine)."""
    pts = np.array([[0.0, 0.0, -0.025], [0.0, 0.025, -0.024]])
    nrm = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # bottom face, side face
    push = np.array([0.0, tilt, 1.0])
    sp = spread_forces_detailed(pts, nrm, np.ones(2), np.zeros(2), [(pts[0], 9.81, 0, push)])
    assert sp.force.tolist() == [pytest.approx(9.81), 0.0]


def test_coincident_labels_keep_their_force() -> None:
    pts, nrm = _plate()
    contact = np.ones(len(pts))
    part = np.full(len(pts), 0)
    c1 = _LabelContact([0, 0, 0.002], [0, 0, -1], 2.0, 0)
    c2 = _LabelContact([0, 0, 0.002], [0, 0, -1], 1.5, 0)  # MuJoCo often reports duplicates
    sp = spread_forces_detailed(pts, nrm, contact, part, [c1, c2])
    assert sp.force.sum() == pytest.approx(3.5)
    assert sorted(sp.merged_into.tolist()) == [-1, 0]
    strict = spread_forces_detailed(pts, nrm, contact, part, [c1, c2], merge_orphans=False)
    assert strict.force.sum() == pytest.approx(2.0)
    assert strict.dropped_force == pytest.approx(1.5)


def test_a_label_with_no_valid_point_is_dropped_and_reported() -> None:
    pts, nrm = _plate()
    sp = spread_forces_detailed(
        pts,
        nrm,
        np.ones(len(pts)),
        np.zeros(len(pts)),
        [_LabelContact([0, 0, 0], [0, 0, -1], 2.0, 9)],
    )
    assert sp.force.sum() == 0.0 and sp.dropped_force == pytest.approx(2.0)


def test_spread_accepts_a_force_label_like_object_and_rejects_bad_contacts() -> None:
    pts, nrm = _plate()

    class _Label:
        contacts = [_LabelContact([0, 0, 0.002], [0, 0, -1], 2.0, 0)]

    f = spread_forces(pts, nrm, np.ones(len(pts)), np.zeros(len(pts)), _Label())
    assert f.sum() == pytest.approx(2.0)
    with pytest.raises(ValueError, match=">= 0"):
        spread_forces(pts, nrm, np.ones(len(pts)), np.zeros(len(pts)), [(np.zeros(3), -1.0, 0)])
    with pytest.raises(ValueError, match="0..15"):
        spread_forces(pts, nrm, np.ones(len(pts)), np.zeros(len(pts)), [(np.zeros(3), 1.0, 16)])


# --------------------------------------------------------------------------------------------
# contact_maps
# --------------------------------------------------------------------------------------------


def _crafted_hand() -> HandMesh:
    """Two 'finger pads' of 3 x 3 vertices: part 3 hovering 1 mm over the plate's top at
    x = -1.5 cm and part 15 touching its bottom at x = +1.5 cm."""
    g = np.linspace(-0.004, 0.004, 3)
    pad = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    v1 = np.c_[pad + [-0.015, 0], np.full(9, 0.003)]
    v2 = np.c_[pad + [0.015, 0], np.full(9, -0.002)]
    verts = np.r_[v1, v2]
    parts = np.r_[np.full(9, 3), np.full(9, 15)]
    return HandMesh(
        verts, np.zeros((0, 3), np.int64), np.zeros((0, 3), np.int64), parts, np.zeros((21, 3))
    )


def test_contact_maps_on_a_crafted_hand() -> None:
    pts, nrm = _plate()
    hand = _crafted_hand()
    contacts = [
        _LabelContact([-0.015, 0, 0.002], [0, 0, -1], 3.0, 3),
        _LabelContact([0.015, 0, -0.002], [0, 0, 1], 3.0, 15),
    ]
    maps = contact_maps(hand, pts, nrm, contacts)
    assert isinstance(maps, ContactMaps)
    assert maps.contact.shape == maps.part.shape == (len(pts),)
    # Directly under pad 1 (1 mm above the top face) the likelihood is 1, and the part is 3.
    under1 = np.argmin(np.linalg.norm(pts - [-0.015, 0, 0.002], axis=1))
    assert maps.contact[under1] == pytest.approx(1.0)
    assert maps.part[under1] == 3
    under2 = np.argmin(np.linalg.norm(pts - [0.015, 0, -0.002], axis=1))
    assert maps.contact[under2] == pytest.approx(1.0) and maps.part[under2] == 15
    far = np.argmin(np.linalg.norm(pts - [0.0, 0.025, 0.002], axis=1))
    assert maps.contact[far] < 0.11
    assert maps.force is not None
    assert maps.force.sum() == pytest.approx(6.0)
    # Forces sit only where the right part touches the right face.
    assert (maps.force[(maps.part == 3) & (nrm[:, 2] < 0)] == 0).all()
    assert (maps.force[(maps.part == 15) & (nrm[:, 2] > 0)] == 0).all()
    # A (vertices, parts) pair as the hand gives the same maps; one name per map (no aliases).
    assert not hasattr(maps, "likelihood") and not hasattr(maps, "parts")
    again = contact_maps((hand.vertices, hand.parts), pts, nrm)
    np.testing.assert_allclose(again.contact, maps.contact)
    assert again.force is None


def test_contact_maps_with_the_real_hand() -> None:
    from forcegrasp.model.hand import HandLayer

    layer = HandLayer.default()
    out = layer()
    mesh = out.mesh(0)
    tip = int(layer.tip_vertex_ids[1])  # index fingertip vertex
    v_tip = mesh.vertices[tip]
    # A 2 cm ball whose surface touches the index tip from the side away from the last joint.
    u = v_tip - mesh.joints[3]
    u /= np.linalg.norm(u)
    centre = v_tip + 0.02 * u
    rng = np.random.default_rng(0)
    d = rng.normal(size=(2048, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts, nrm = centre + 0.02 * d, d
    maps = contact_maps(out, pts, nrm)
    assert ((maps.contact >= 0) & (maps.contact <= 1)).all()
    assert ((maps.part >= 0) & (maps.part < 16)).all()
    best = np.argmax(maps.contact)
    assert maps.contact[best] > 0.5
    assert maps.part[best] == 3  # index3, the index finger's distal part
    # The far side of the ball is not in contact.
    assert maps.contact[np.argmax(d @ u)] < 0.05
