"""Pieces of the pose optimiser with answers known by hand (no hand model needed)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from forcegrasp.model.optimize import losses as L
from forcegrasp.model.optimize.force_closure import energy_at_solution, force_closure_qp
from forcegrasp.model.optimize.registration import (
    axis_angle_to_matrix,
    matrix_to_axis_angle,
    rigid_to_hand_params,
    weighted_kabsch,
)

G = 9.81


def _random_rotations(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    q = torch.randn(n, 4, generator=g, dtype=torch.float64)
    q = q / q.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(n, 3, 3)  # fmt: skip


def test_kabsch_recovers_exact_rigid_motion_with_weights():
    rot = _random_rotations(5, 0)
    g = torch.Generator().manual_seed(1)
    src = torch.randn(5, 4, 3, generator=g, dtype=torch.float64) * 0.05
    t = torch.randn(5, 3, generator=g, dtype=torch.float64) * 0.1
    dst = src @ rot.transpose(1, 2) + t[:, None]
    w = torch.rand(5, 4, generator=g, dtype=torch.float64) + 0.1
    r_hat, t_hat = weighted_kabsch(src, dst, w)
    assert torch.allclose(r_hat, rot, atol=1e-10)
    assert torch.allclose(t_hat, t, atol=1e-10)


def test_kabsch_weights_matter_for_noisy_targets():
    # Three exact correspondences and one outlier: with the outlier weighted ~0 the fit is exact.
    src = torch.tensor([[[0.0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]], dtype=torch.float64)
    dst = src.clone()
    dst[0, 3] += torch.tensor([0.05, 0.0, 0.0], dtype=torch.float64)
    w = torch.tensor([[1.0, 1.0, 1.0, 1e-12]], dtype=torch.float64)
    r_hat, t_hat = weighted_kabsch(src, dst, w)
    assert torch.allclose(r_hat[0], torch.eye(3, dtype=torch.float64), atol=1e-8)
    r_u, _ = weighted_kabsch(src, dst, None)
    assert not torch.allclose(r_u[0], torch.eye(3, dtype=torch.float64), atol=1e-3)


def test_kabsch_never_returns_a_reflection():
    src = torch.randn(1, 6, 3, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    dst = src * torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64)  # a mirror image
    r_hat, _ = weighted_kabsch(src, dst)
    assert torch.linalg.det(r_hat[0]) == pytest.approx(1.0, abs=1e-10)


def test_kabsch_rejects_bad_input():
    with pytest.raises(ValueError):
        weighted_kabsch(torch.zeros(1, 3, 3), torch.zeros(1, 4, 3))
    with pytest.raises(ValueError):
        weighted_kabsch(torch.zeros(1, 3, 3), torch.zeros(1, 3, 3), -torch.ones(1, 3))


def test_axis_angle_round_trip_including_near_pi_and_zero():
    aa = torch.tensor(
        [[0.0, 0.0, 0.0], [1e-9, 0, 0], [0.3, -0.2, 0.1], [np.pi - 1e-7, 0, 0], [0, 2.0, 1.0]],
        dtype=torch.float64,
    )
    r = axis_angle_to_matrix(aa)
    back = axis_angle_to_matrix(matrix_to_axis_angle(r))
    assert torch.allclose(r, back, atol=1e-6)


def test_rigid_to_hand_params_rotates_about_the_root_joint():
    rot = _random_rotations(2, 5)
    t = torch.tensor([[0.1, 0.2, 0.3], [-0.1, 0.0, 0.05]], dtype=torch.float64)
    j0 = torch.tensor([0.01, -0.02, 0.03], dtype=torch.float64)
    go, transl = rigid_to_hand_params(rot, t, j0)
    x = torch.tensor([0.05, 0.07, -0.01], dtype=torch.float64)
    # MANO: v = R (x - j0) + j0 + transl must equal R x + t.
    r = axis_angle_to_matrix(go)
    mano = (r @ (x - j0)) + j0 + transl
    want = (rot @ x) + t
    assert torch.allclose(mano, want, atol=1e-9)


def test_force_closure_single_support_and_too_weak_squeeze():
    r = force_closure_qp(np.array([[0.0, 0, -0.05]]), np.array([[0.0, 0, -1]]))
    assert r.energy < 1e-5 and r.forces_n[0] == pytest.approx(G, rel=1e-3)
    # Two horizontal contacts, friction mu = 1 and each force capped at 2 N: friction holds 4 N of
    # the 9.81 N weight, so the residual acceleration is (9.81 - 4) m/s^2.
    p = np.array([[0.05, 0, 0], [-0.05, 0, 0]])
    r = force_closure_qp(p, p / 0.05, max_force_n=2.0)
    assert r.energy == pytest.approx((G - 4.0) ** 2, rel=1e-4)
    assert np.allclose(r.forces_n, 2.0, atol=1e-4)
    # With a 10 N cap the squeeze holds: E = 0 with |gamma| or |delta| <= 1.
    r = force_closure_qp(p, p / 0.05, max_force_n=10.0)
    assert r.energy < 1e-6
    assert np.all(np.abs(r.gamma) <= 1 + 1e-6) and np.all(np.abs(r.delta) <= 1 + 1e-6)


def test_force_closure_contact_on_top_cannot_hold_and_none_gives_g2():
    r = force_closure_qp(np.array([[0.0, 0, 0.05]]), np.array([[0.0, 0, 1.0]]))
    assert r.energy == pytest.approx(G**2, rel=1e-6)
    r = force_closure_qp(np.zeros((0, 3)), np.zeros((0, 3)))
    assert r.energy == pytest.approx(G**2)


def test_force_closure_energy_invariant_to_rotating_scene_and_gravity():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(4, 3))
    p = 0.05 * p / np.linalg.norm(p, axis=1, keepdims=True)
    n = p / 0.05
    kw = dict(max_force_n=3.0, inertia=0.4 * 0.05**2)
    e0 = force_closure_qp(p, n, **kw).energy
    rot = _random_rotations(1, 9)[0].numpy()
    e1 = force_closure_qp(
        p @ rot.T, n @ rot.T, gravity_mps2=rot @ np.array([0, 0, -G]), **kw
    ).energy
    assert e1 == pytest.approx(e0, rel=1e-4, abs=1e-6)


def test_energy_at_solution_matches_qp_and_its_gradient_matches_finite_differences():
    p = np.array([[0.05, 0, 0.01], [-0.05, 0, 0.0], [0, 0.0, -0.04]])
    n = p / np.linalg.norm(p, axis=1, keepdims=True)
    inertia = 0.4 * 0.05**2
    s = np.array([1.0, 0.8, 0.5])
    sol = force_closure_qp(p, n, strength=s, max_force_n=3.0, inertia=inertia, force_reg=0.0)
    st = torch.tensor(s, requires_grad=True)
    e = energy_at_solution(torch.tensor(p), torch.tensor(n), st, sol, inertia=inertia)
    assert float(e.detach()) == pytest.approx(sol.energy, rel=1e-6)
    e.backward()
    eps = 1e-4
    for k in range(3):
        s2 = s.copy()
        s2[k] -= eps
        e2 = force_closure_qp(
            p, n, strength=s2, max_force_n=3.0, inertia=inertia, force_reg=0.0
        ).energy
        assert float(st.grad[k]) == pytest.approx(
            (sol.energy - e2) / eps, abs=2e-3 * max(1, abs(float(st.grad[k])))
        )


def test_keypoint_loss_and_part_centres():
    joints = torch.zeros(1, 21, 3)
    joints[0, :, 0] = torch.arange(21, dtype=torch.float32)
    c = L.part_centres_from_joints(joints)
    assert c.shape == (1, 16, 3)
    assert float(c[0, 0, 0]) == pytest.approx((0 + 1 + 4 + 7 + 10 + 13) / 6)
    assert float(c[0, 3, 0]) == pytest.approx(
        (3 + 17) / 2
    )  # index distal: joint 3 and index tip 17
    assert float(c[0, 15, 0]) == pytest.approx(
        (15 + 16) / 2
    )  # thumb distal: joint 15 and thumb tip
    tgt = c[:, [0, 3]].clone()
    tgt[0, 1, 1] += 0.01
    v = L.keypoint_loss(c, torch.tensor([[0, 3]]), tgt, torch.ones(1, 2))
    assert float(v[0]) == pytest.approx(1e-4, rel=1e-5)


def test_inside_test_and_sdf_penetration_on_a_crafted_cube_hand():
    # A cube "hand" of side 2 cm centred at the origin; one object point inside at depth 4 mm below
    # the top face, one outside.
    import trimesh

    box = trimesh.creation.box(extents=(0.02, 0.02, 0.02))
    v = torch.tensor(box.vertices, dtype=torch.float32)[None]
    f = torch.tensor(box.faces, dtype=torch.long)
    # Subdivide so the nearest vertex is above the point.
    box2 = box.subdivide().subdivide().subdivide()
    v = torch.tensor(box2.vertices, dtype=torch.float32)[None]
    f = torch.tensor(box2.faces, dtype=torch.long)
    nrm = L.vertex_normals(v, f)
    pts = torch.tensor([[0.0, 0.0, 0.006], [0.0, 0.0, 0.02]])
    parts = torch.zeros(v.shape[1], dtype=torch.long)
    per_part, nearest = L.part_distances(pts, v, parts)
    depth = L.inside_hand_penetration(pts, v, nrm, nearest)
    assert float(depth[0]) == pytest.approx(0.004, abs=2e-4)
    assert float(per_part[0, 1, 0]) == pytest.approx(0.01, abs=1e-4)
    assert float(L.sdf_penetration(torch.tensor([[-0.002, 0.001, -0.001]]))[0]) == pytest.approx(
        0.003
    )


def test_contact_loss_by_part_uses_the_target_part():
    # Two parts: part 0 touches object point 0, part 1 is 1 cm away from it.
    pts = torch.tensor([[0.0, 0.0, 0.0]])
    v = torch.tensor([[[0.0, 0.0, 0.0005], [0.0, 0.0, 0.01]]])
    parts = torch.tensor([0, 1])
    c1 = torch.ones(1, 1)

    def loss(target_part: int, use_part: bool) -> float:
        idx, nearest = L.target_vertex_index(
            pts, v, parts, torch.tensor([[target_part]]), torch.tensor([[use_part]])
        )
        assert int(nearest[0, 0]) == 0
        return float(L.contact_loss_at(L.distances_to(pts, v, idx), c1)[0])

    assert loss(0, True) == pytest.approx(0.0, abs=1e-6)
    assert loss(1, True) == pytest.approx(0.9, abs=1e-3)  # C = 1 mm / 10 mm against a target of 1
    assert loss(1, False) == pytest.approx(0.0, abs=1e-6)  # below the threshold: any part counts


def test_self_penetration_zero_apart_positive_when_fingers_cross():
    joints = torch.zeros(1, 21, 3)
    # Lay each finger along +y at a different x, 3 cm apart.
    from forcegrasp.model.hand.constants import FINGER_JOINTS, FINGER_TIP_KEYPOINT

    for k, (f, js) in enumerate(FINGER_JOINTS.items()):
        for i, j in enumerate((*js, FINGER_TIP_KEYPOINT[f])):
            joints[0, j] = torch.tensor([0.03 * k, 0.02 * (i + 1), 0.0])
    assert float(L.self_penetration(joints, 0.007)[0]) == 0.0
    crossed = joints.clone()
    crossed[0, FINGER_TIP_KEYPOINT["index"]] = joints[0, FINGER_TIP_KEYPOINT["middle"]]
    assert float(L.self_penetration(crossed, 0.007)[0]) > 0.0
