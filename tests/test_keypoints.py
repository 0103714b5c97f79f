"""Keypoint selection: supportive combinations, slim objects, and forces steering the choice."""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np
import pytest

from forcegrasp.model.contact import ContactMaps
from forcegrasp.model.keypoints import (
    aggregate_cluster,
    cluster_points,
    select_keypoints,
    select_keypoints_from_maps,
    select_keypoints_many,
)
from forcegrasp.model.stability import stability_energy

G = 9.81
R = 0.04  # sphere radius, metres


def _sphere(n: int = 2048) -> tuple[np.ndarray, np.ndarray]:
    """Fibonacci samples of a 4 cm sphere centred on the CoM."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = math.pi * (1 + 5**0.5) * i
    d = np.c_[np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)]
    return R * d, d


def _maps(
    normals: np.ndarray, patches: list[tuple[list[float], int, float]], half_angle_deg: float = 15
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contact patches: (direction, part, total normal force N) spread evenly on the samples within
    ``half_angle_deg`` of the direction. Returns contact, part, force maps."""
    n = len(normals)
    contact, part, force = np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n)
    cos = math.cos(math.radians(half_angle_deg))
    for u, p, f in patches:
        u = np.asarray(u, dtype=np.float64) / np.linalg.norm(u)
        m = normals @ u > cos
        contact[m], part[m], force[m] = 1.0, p, f / m.sum()
    return contact, part, force


def test_cluster_points_splits_by_distance_and_normal() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(20, 3)) * 0.005
    b = a + [0.2, 0, 0]  # far away
    c = a * 0.2 + [0, 0, 0.001]  # close, but facing the other way
    pts = np.r_[a, b, c]
    nrm = np.r_[np.tile([0, 0, 1.0], (40, 1)), np.tile([0, 0, -1.0], (20, 1))]
    lab = cluster_points(pts, nrm)
    assert len(set(lab[:20])) == 1 and len(set(lab[20:40])) == 1 and len(set(lab[40:])) == 1
    assert len(set(lab)) == 3
    assert lab[0] == 0  # numbered by first appearance
    assert cluster_points(pts[:1], nrm[:1]).tolist() == [0]


def test_aggregate_cluster_is_force_weighted_and_sums_the_force() -> None:
    pts = np.array([[0.0, 0, 0], [0.01, 0, 0]])
    nrm = np.array([[0.0, 0, 1], [0.0, 1, 0]])
    centre, normal, total = aggregate_cluster(pts, nrm, np.array([3.0, 1.0]))
    np.testing.assert_allclose(centre, [0.0025, 0, 0])
    np.testing.assert_allclose(normal, np.array([0, 1, 3]) / math.sqrt(10))
    assert total == 4.0
    c0, _, t0 = aggregate_cluster(pts, nrm, np.zeros(2))  # no force: plain mean
    np.testing.assert_allclose(c0, [0.005, 0, 0])
    assert t0 == 0.0


def test_sphere_held_from_below_and_two_sides_gets_the_supportive_combination() -> None:
    pts, nrm = _sphere()
    patches = [
        ([0, 0, -1], 0, G),  # palm under the ball carrying its weight
        ([1, 0, 0], 3, 4.0),  # index pad on +x
        ([-1, 0, 0], 15, 4.0),  # thumb on -x: balances the index
        ([0, 0, 1], 6, 8.0),  # middle finger pushing down from the top
        ([0, 1, 0], 9, 6.0),  # pinky pushing from +y, unbalanced
    ]
    c, p, f = _maps(nrm, patches)
    sel = select_keypoints(pts, nrm, c, p, f)
    assert sel.parts.tolist() == [0, 3, 15]
    assert sel.energy < 1e-8
    # It is a real choice: every other combination is clearly worse.
    others = np.sort(sel.combination_energies)
    assert others[1] > 1e-3
    assert len(sel.combination_energies) == math.comb(5, 3)
    assert sel.energy == pytest.approx(sel.combination_energies.min())
    # Centres sit on the patches, targets 5 mm outside along the normal, forces are the totals.
    expected_dirs = {0: [0, 0, -1], 3: [1, 0, 0], 15: [-1, 0, 0]}
    for k, part in enumerate(sel.parts):
        u = np.asarray(expected_dirs[int(part)], dtype=np.float64)
        assert sel.normals[k] @ u > 0.999  # up to the sampling's asymmetry
        assert np.linalg.norm(sel.targets[k]) == pytest.approx(
            np.linalg.norm(sel.centres[k]) + 0.005
        )
    np.testing.assert_allclose(sel.forces, [G, 4.0, 4.0])
    np.testing.assert_allclose(sel.targets, sel.centres + 0.005 * sel.normals)
    # The chosen energy is the stability energy of the three keypoints (object inertia).
    e = stability_energy(sel.centres, sel.normals, sel.forces, inertia=0.4 * R**2).energy
    assert e == pytest.approx(sel.energy, abs=1e-8)


def test_slim_object_keypoint_is_not_inside() -> None:
    # A 10 x 10 cm plate, 8 mm thick; the palm's contact map covers BOTH faces near the centre
    # (labels noisy or a palm wrapped round the edge): one cluster per face.
    g = np.linspace(-0.05, 0.05, 21)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    half = 0.004
    pts = np.r_[np.c_[xy, np.full(len(xy), half)], np.c_[xy, np.full(len(xy), -half)]]
    nrm = np.r_[np.tile([0, 0, 1.0], (len(xy), 1)), np.tile([0, 0, -1.0], (len(xy), 1))]
    near = (np.abs(pts[:, 0]) < 0.02) & (np.abs(pts[:, 1]) < 0.02)
    contact = near.astype(np.float64)
    part = np.zeros(len(pts), dtype=np.int64)
    force = np.zeros(len(pts))
    top, bottom = near & (nrm[:, 2] > 0), near & (nrm[:, 2] < 0)
    force[top], force[bottom] = 5.0 / top.sum(), 5.0 / bottom.sum()
    # Another part presses down elsewhere on the top.
    other = (np.abs(pts[:, 0] - 0.04) < 0.006) & (np.abs(pts[:, 1]) < 0.006) & (nrm[:, 2] > 0)
    contact[other], part[other], force[other] = 1.0, 15, 2.0 / other.sum()
    sel = select_keypoints(pts, nrm, contact, part, force)
    k = int(np.nonzero(sel.parts == 0)[0][0])
    assert len(sel.candidates[0]) == 2  # the two faces
    # The palm's keypoint is on the supporting (bottom) face, its target outside the plate.
    assert sel.centres[k][2] == pytest.approx(-half, abs=1e-9)
    np.testing.assert_allclose(sel.normals[k], [0, 0, -1], atol=1e-9)
    assert sel.targets[k][2] < -half - 0.0049
    # Without the clustering (one cluster, no normal term) the centre falls inside the plate.
    merged = select_keypoints(
        pts, nrm, contact, part, force, cluster_distance=10.0, normal_weight=0.0
    )
    km = int(np.nonzero(merged.parts == 0)[0][0])
    assert abs(merged.centres[km][2]) < 1e-9


def _steering_patches(bottom: float, side_y: float, side_x: tuple[float, float]) -> list:
    return [
        ([0, 0, -1], 0, bottom),
        ([1, 0, 0], 3, side_x[0]),
        ([-1, 0, 0], 15, side_x[1]),
        ([0, 1, 0], 6, side_y),
        ([0, -1, 0], 9, side_y),
    ]


def test_forces_change_the_choice() -> None:
    pts, nrm = _sphere()
    # Same contact geometry, two force maps.
    c1, p1, f1 = _maps(nrm, _steering_patches(bottom=G, side_y=3.0, side_x=(0.5, 0.1)))
    c2, p2, f2 = _maps(nrm, _steering_patches(bottom=0.2, side_y=0.2, side_x=(8.0, 8.0)))
    np.testing.assert_array_equal(c1, c2)
    np.testing.assert_array_equal(p1, p2)
    s1 = select_keypoints(pts, nrm, c1, p1, f1)
    s2 = select_keypoints(pts, nrm, c2, p2, f2)
    # Palm carries the weight, the y-pair balances: {palm, 6, 9}. Strong x-squeeze: {3, 15, .}.
    assert s1.parts.tolist() == [0, 6, 9]
    assert {3, 15} <= set(s2.parts.tolist())
    assert s1.energy < 1e-8 and s2.energy < 1e-8
    # The authors' code overwrote every part force with 11.374 N: then both maps give one answer.
    const = np.where(f1 > 0, 1.0, 0.0)
    sc = []
    for c, p in ((c1, p1), (c2, p2)):
        fc = np.zeros_like(const)
        for h in np.unique(p[c > 0]):
            m = (p == h) & (c > 0)
            fc[m] = 11.374 / m.sum()
        sc.append(select_keypoints(pts, nrm, c, p, fc).parts.tolist())
    # Blind to the forces, it picks neither force-aware answer (it picks {palm, 3, 6}).
    assert sc[0] == sc[1]
    assert sc[0] != s1.parts.tolist() and sc[0] != s2.parts.tolist()


def test_fewer_contact_parts_than_keypoints_and_none() -> None:
    pts, nrm = _sphere(512)
    c, p, f = _maps(nrm, [([1, 0, 0], 3, 6.0), ([-1, 0, 0], 15, 6.0)])
    sel = select_keypoints(pts, nrm, c, p, f, n_kp=3)
    assert sel.parts.tolist() == [3, 15]
    # A squeeze of 2 x 6 N holds 9.81 N with mu = 1 (up to the samples' slight asymmetry).
    assert sel.energy < 1e-3
    assert sel.combinations.shape == (1, 2)
    none = select_keypoints(pts, nrm, np.zeros(len(pts)), np.zeros(len(pts)), np.zeros(len(pts)))
    assert none.n_keypoints == 0 and none.energy == pytest.approx(G**2)
    assert none.targets.shape == (0, 3)


def test_contact_threshold_and_force_bookkeeping() -> None:
    pts, nrm = _sphere()
    c, p, f = _maps(nrm, _steering_patches(bottom=G, side_y=3.0, side_x=(2.0, 2.0)))
    c = np.where(c > 0, 0.15, 0.0)  # weak contact: counts at 0.11, not at 0.22
    sel = select_keypoints(pts, nrm, c, p, f)
    assert len(sel.contact_parts) == 5
    # Every part has one cluster here, so the part forces are the map's totals per part.
    for h, fh in zip(sel.contact_parts, sel.part_forces, strict=True):
        assert fh == pytest.approx(f[p == h].sum())
    assert select_keypoints(pts, nrm, c, p, f, contact_threshold=0.22).n_keypoints == 0
    # All combinations were evaluated and are reported with their parts.
    assert sel.combinations.shape == (10, 3)
    assert {tuple(r) for r in sel.combinations.tolist()} == set(combinations([0, 3, 6, 9, 15], 3))
    maps = ContactMaps(contact=c, part=p, force=f)
    again = select_keypoints_from_maps(maps, pts, nrm)
    assert again.parts.tolist() == sel.parts.tolist()
    with pytest.raises(ValueError, match="no force map"):
        select_keypoints_from_maps(ContactMaps(contact=c, part=p), pts, nrm)


def test_bad_maps_raise() -> None:
    pts, nrm = _sphere(64)
    z = np.zeros(64)
    with pytest.raises(ValueError, match=">= 0"):
        select_keypoints(pts, nrm, z, z, -np.ones(64))
    with pytest.raises(ValueError, match="0..15"):
        select_keypoints(pts, nrm, z, np.full(64, 16), z)
    with pytest.raises(ValueError, match="like the points"):
        select_keypoints(pts, nrm, z[:10], z, z)
    with pytest.raises(ValueError, match="n_kp"):
        select_keypoints(pts, nrm, z, z, z, n_kp=0)


def _same_selection(a, b) -> bool:
    arrays = ("parts", "centres", "normals", "targets", "forces", "contact_parts", "part_centres",
              "part_normals", "part_forces", "combinations", "combination_energies")  # fmt: skip
    return (
        all(np.array_equal(getattr(a, f), getattr(b, f)) for f in arrays)
        and a.energy == b.energy
        and a.visit_order == b.visit_order
        and a.chosen_cluster == b.chosen_cluster
        and {h: [c.energy for c in cs] for h, cs in a.candidates.items()}
        == {h: [c.energy for c in cs] for h, cs in b.candidates.items()}
    )


def test_many_selections_in_step_are_the_single_selections_bit_for_bit() -> None:
    """``select_keypoints_many`` runs the selections together and solves each round's energies in
    shared batches; every selection, energy and cluster choice is exactly ``select_keypoints``'s,
    whatever the number of parts and clusters of the others (an empty map included)."""
    pts, nrm = _sphere(1024)
    rng = np.random.default_rng(3)
    maps = []
    for k in range(9):
        parts = rng.choice(16, size=int(rng.integers(1, 7)), replace=False)
        patches = [(list(rng.normal(size=3)), int(h), float(rng.exponential(5.0))) for h in parts]
        maps.append(_maps(nrm, patches, half_angle_deg=float(rng.uniform(8, 30))))
        if k == 4:
            maps.append((np.zeros(len(pts)), np.zeros(len(pts)), np.zeros(len(pts))))
    g = np.array([0.0, -3.0, -9.0])
    many = select_keypoints_many(pts, nrm, maps, gravity_mps2=g)
    assert len(many) == len(maps) and many[5].n_keypoints == 0
    assert sum(s.n_keypoints == 3 for s in many) >= 5
    for sel, (c, p, f) in zip(many, maps, strict=True):
        assert _same_selection(sel, select_keypoints(pts, nrm, c, p, f, gravity_mps2=g))
    assert select_keypoints_many(pts, nrm, []) == []
    bad = (np.zeros(len(pts)), np.zeros(len(pts)), -np.ones(len(pts)))
    with pytest.raises(ValueError, match="forces"):
        select_keypoints_many(pts, nrm, [maps[0], bad])
