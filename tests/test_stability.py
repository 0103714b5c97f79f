"""Stability energy and loss: answers known by hand, invariances, and the batched solver vs OSQP."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from forcegrasp.model.stability import (
    default_inertia,
    energy_gap_bound,
    padded_widths,
    stability_energies_of_calls,
    stability_energy,
    stability_energy_batch,
    stability_energy_many,
    stability_loss,
    tangent_basis,
    wrench_system,
)

G = 9.81
R = 0.05  # metres: contacts on a 5 cm sphere/box around the CoM


def _random_problem(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    scale = rng.choice([0.5, 3.0, 10.0])
    f = rng.exponential(scale, size=n) * (rng.random(n) < 0.8)
    return R * d, d, f


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


# --------------------------------------------------------------------------------------------
# Answers known by hand
# --------------------------------------------------------------------------------------------


def test_single_contact_under_com_carrying_mg_is_stable() -> None:
    r = stability_energy([[0, 0, -R]], [[0, 0, -1]], [G])
    assert r.energy == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(r.a, 0.0, atol=1e-9)
    np.testing.assert_allclose(r.alpha, 0.0, atol=1e-9)


def test_single_contact_under_com_with_half_mg() -> None:
    for solver in ("osqp", "batched"):
        r = stability_energy([[0, 0, -R]], [[0, 0, -1]], [G / 2], solver=solver)
        assert r.energy == pytest.approx((G / 2) ** 2, rel=1e-9)
        np.testing.assert_allclose(r.a, [0, 0, -G / 2], atol=1e-9)
        # Friction at the bottom is horizontal: it cannot help, and any of it would only add
        # linear and angular acceleration, so the optimum uses none.
        np.testing.assert_allclose(r.gamma, 0.0, atol=1e-6)
        np.testing.assert_allclose(r.delta, 0.0, atol=1e-6)


def test_contact_off_the_centre_line_leaves_the_torque() -> None:
    d, inertia = 0.02, 1e-3
    p, n = [[d, 0.0, -R]], [[0.0, 0.0, -1.0]]
    # Without friction the torque d m g about -y is all that is left: E = (d m g / I)^2.
    r0 = stability_energy(p, n, [G], mu=0.0, inertia=inertia)
    assert r0.energy == pytest.approx((d * G / inertia) ** 2, rel=1e-9)
    np.testing.assert_allclose(r0.alpha, [0.0, -d * G / inertia, 0.0], rtol=1e-9, atol=1e-9)
    # With friction, a horizontal friction force f_x trades linear acceleration f_x / m against
    # torque (R f_x + d m g) / I: min_f f^2 + (R f + d g)^2 / I^2 = (d g / I)^2 / (1 + R^2 / I^2).
    c, b = d * G / inertia, R / inertia
    expected = c**2 / (1.0 + b**2)
    for solver in ("osqp", "batched"):
        r1 = stability_energy(p, n, [G], mu=1.0, inertia=inertia, solver=solver)
        assert r1.energy == pytest.approx(expected, rel=1e-7)
        assert r1.energy < r0.energy


def test_two_opposing_contacts_hold_by_friction_when_squeezing_enough() -> None:
    p = [[R, 0, 0], [-R, 0, 0]]
    n = [[1, 0, 0], [-1, 0, 0]]
    # Each pad can carry mu F vertically: 2 mu F >= m g holds the object.
    strong = stability_energy(p, n, [6.0, 6.0])
    assert strong.energy == pytest.approx(0.0, abs=1e-9)
    weak = stability_energy(p, n, [3.0, 3.0])
    assert weak.energy == pytest.approx((G - 6.0) ** 2, rel=1e-8)
    half_mu = stability_energy(p, n, [6.0, 6.0], mu=0.5)
    assert half_mu.energy == pytest.approx((G - 6.0) ** 2, rel=1e-8)
    # Friction saturates on both pads in the weak case.
    assert np.abs(np.concatenate([weak.gamma, weak.delta])).max() == pytest.approx(1.0, abs=1e-6)


def test_no_contacts_gives_gravity_squared() -> None:
    r = stability_energy(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    assert r.energy == pytest.approx(G**2)
    assert r.gamma.shape == (0,) and r.solver == "none"
    z = stability_energy([[0, 0, -R]], [[0, 0, -1]], [0.0])
    assert z.energy == pytest.approx(G**2)
    g = np.array([1.0, -2.0, 3.0])
    assert stability_energy(
        np.zeros((0, 3)), np.zeros((0, 3)), [], gravity_mps2=g
    ).energy == pytest.approx(g @ g)
    b = stability_energy_batch(np.zeros((2, 0, 3)), np.zeros((2, 0, 3)), np.zeros((2, 0)))
    np.testing.assert_allclose(b.energy, G**2)


def test_pushing_the_wrong_way_is_worse_than_nothing() -> None:
    # A contact on top pushing down adds to gravity.
    r = stability_energy([[0, 0, R]], [[0, 0, 1]], [2.0])
    assert r.energy == pytest.approx((G + 2.0) ** 2, rel=1e-9)


def test_default_inertia_is_the_ball_approximation() -> None:
    p = np.array([[0.03, 0, 0], [0, -0.05, 0], [0.01, 0.01, 0.01]])
    assert float(default_inertia(p, np.zeros(3), 1.0)) == pytest.approx(0.4 * 0.05**2)
    assert float(default_inertia(p, np.zeros(3), 2.0)) == pytest.approx(0.8 * 0.05**2)


def test_tangent_basis_is_orthonormal_and_right_handed() -> None:
    rng = np.random.default_rng(3)
    n = rng.normal(size=(200, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n[0] = [0, 0, -1]  # parallel to gravity: falls back to the lever arm
    p = 0.05 * n + 0.01 * rng.normal(size=(200, 3))
    b, t = tangent_basis(n, p, np.zeros(3), np.array([0, 0, -9.81]))
    for u, v in ((b, t), (b, n), (t, n)):
        np.testing.assert_allclose(np.sum(u * v, axis=1), 0.0, atol=1e-12)
    for u in (b, t):
        np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(b, t), n, atol=1e-12)


def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError, match="forces must be >= 0|can only push"):
        stability_energy([[0, 0, -R]], [[0, 0, -1]], [-1.0])
    with pytest.raises(ValueError, match="shape"):
        stability_energy([[0, 0]], [[0, 0, -1]], [1.0])
    with pytest.raises(ValueError, match="zero-length normal"):
        stability_energy([[0, 0, -R]], [[0, 0, 0]], [1.0])
    with pytest.raises(ValueError, match="finite"):
        stability_energy([[0, 0, np.nan]], [[0, 0, -1]], [1.0])


# --------------------------------------------------------------------------------------------
# Invariances and solver agreement
# --------------------------------------------------------------------------------------------


def test_energy_is_invariant_to_rotating_the_scene_with_gravity() -> None:
    rng = np.random.default_rng(7)
    g = np.array([0.0, 0.0, -G])
    for _ in range(10):
        p, n, f = _random_problem(rng, int(rng.integers(2, 8)))
        rot = _rotation(rng)
        e0 = stability_energy(p, n, f, gravity_mps2=g).energy
        e1 = stability_energy(p @ rot.T, n @ rot.T, f, gravity_mps2=rot @ g).energy
        assert e1 == pytest.approx(e0, rel=1e-6, abs=1e-8)


def test_batched_solver_matches_osqp() -> None:
    rng = np.random.default_rng(0)
    problems = [_random_problem(rng, int(rng.integers(1, 20))) for _ in range(60)]
    problems += [_random_problem(rng, 100) for _ in range(2)]
    batch = stability_energy_many(problems)
    exact = np.array([stability_energy(*pr).energy for pr in problems])
    np.testing.assert_allclose(batch.energy, exact, rtol=0, atol=1e-6)
    assert batch.converged.all()
    # The certificate really bounds the error.
    assert (batch.energy - exact <= batch.gap_bound + 1e-9).all()
    # Friction coefficients respect the box and the reported accelerations are consistent.
    assert np.abs(batch.gamma).max() <= 1.0 and np.abs(batch.delta).max() <= 1.0
    np.testing.assert_allclose(
        np.sum(batch.a**2, axis=1) + np.sum(batch.alpha**2, axis=1), batch.energy, rtol=1e-12
    )


def test_batched_padding_does_not_change_the_answer() -> None:
    rng = np.random.default_rng(5)
    p, n, f = _random_problem(rng, 6)
    alone = stability_energy_batch(p[None], n[None], f[None]).energy[0]
    pp = np.concatenate([p, rng.normal(size=(4, 3))])[None]
    nn = np.concatenate([n, np.tile([0, 0, 1.0], (4, 1))])[None]
    ff = np.concatenate([f, rng.exponential(size=4)])[None]
    mask = np.arange(10)[None] < 6
    padded = stability_energy_batch(pp, nn, ff, mask=mask)
    assert padded.energy[0] == pytest.approx(alone, abs=1e-9)
    assert (padded.gamma[0, 6:] == 0).all()


def test_a_given_inertia_holds_for_problems_of_every_size() -> None:
    """Problems of sizes in different powers of two are solved in groups; a scalar inertia reaches
    every group (it was once dropped there, for the ball approximation of each problem)."""
    rng = np.random.default_rng(4)
    problems = [_random_problem(rng, k) for k in (2, 3, 9, 17)]
    problems = [(p * 1.7, n, f) for p, n, f in problems]  # inertia 0.02 differs from the ball's
    many = stability_energy_many(problems, inertia=0.02).energy
    alone = [stability_energy(*pr, inertia=0.02).energy for pr in problems]
    np.testing.assert_allclose(many, alone, rtol=0, atol=1e-6)
    ball = [stability_energy(*pr).energy for pr in problems]
    assert np.abs(np.array(ball) - alone).max() > 1e-3


def test_padded_widths_follow_the_size_groups_of_one_call() -> None:
    """Counts up to the same power of two share the largest count of their group in the call."""
    assert padded_widths([1, 3, 4, 5, 9, 2]).tolist() == [1, 4, 4, 5, 9, 2]
    assert padded_widths([7]).tolist() == [7]


def test_calls_solved_together_give_each_call_its_own_energies_bit_for_bit() -> None:
    """``stability_energies_of_calls`` merges many calls' problems into batches of equal padded
    width; the solver treats each problem of a batch on its own, so every energy is exactly the one
    ``stability_energy_many`` gives its own call (the keypoint selection relies on it)."""
    rng = np.random.default_rng(11)
    calls = [
        [_random_problem(rng, int(rng.integers(1, 14))) for _ in range(int(rng.integers(1, 7)))]
        for _ in range(12)
    ]
    calls.insert(3, [])
    inertia = 0.4 * R**2
    g = (1.0, -2.0, -9.0)
    together = stability_energies_of_calls(calls, gravity_mps2=g, inertia=inertia)
    assert [len(e) for e in together] == [len(c) for c in calls]
    for call, energies in zip(calls, together, strict=True):
        if call:
            alone = stability_energy_many(call, gravity_mps2=g, inertia=inertia).energy
            np.testing.assert_array_equal(energies, alone)
    assert stability_energies_of_calls([], inertia=inertia) == []


def test_gap_bound_is_zero_at_a_known_optimum() -> None:
    p = np.array([[R, 0, 0], [-R, 0, 0]])
    n = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    f = np.array([3.0, 3.0])
    a_mat, c = wrench_system(p, n, f, np.zeros(3), np.array([0, 0, -G]), 1.0, 1.0, np.array(1e-3))
    r = stability_energy(p, n, f, inertia=1e-3)
    x = np.concatenate([r.gamma, r.delta])
    assert float(energy_gap_bound(a_mat, c, x)) == pytest.approx(0.0, abs=1e-6)
    # A poor feasible point has a large certified gap.
    assert float(energy_gap_bound(a_mat, c, np.zeros(4))) > 1.0


# --------------------------------------------------------------------------------------------
# The differentiable loss
# --------------------------------------------------------------------------------------------


def _t(x: object) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=np.float64))


def test_loss_of_a_single_supporting_contact() -> None:
    p = _t([[[0, 0, -R]]])
    n = _t([[[0, 0, -1]]])
    for f, expected in ((G / 2, G / 2), (G, 0.0), (2 * G, G), (0.0, G)):
        loss = stability_loss(p, n, _t([[f]]))
        assert float(loss[0]) == pytest.approx(expected, abs=1e-9)
    assert float(stability_loss(p, n, _t([[G / 2]]), form="log")[0]) == pytest.approx(
        np.log1p(G / 2)
    )


def test_loss_gradient_points_towards_more_supportive_force() -> None:
    p = _t([[[0, 0, -R], [0.01, 0.02, -0.045]]])
    n = _t([[[0, 0, -1], [0.2, 0.4, -0.9]]])
    f = _t([[2.0, 1.0]]).requires_grad_(True)
    loss = stability_loss(p, n, f)
    loss.sum().backward()
    assert f.grad is not None
    assert (f.grad < 0).all()  # more push from below lowers the loss
    # A step along -grad lowers it.
    with torch.no_grad():
        f2 = f - 0.1 * f.grad
    assert float(stability_loss(p, n, f2)[0]) < float(loss[0].detach())


def test_loss_of_the_squeeze() -> None:
    p = _t([[[R, 0, 0], [-R, 0, 0]]])
    n = _t([[[1, 0, 0], [-1, 0, 0]]])
    assert float(stability_loss(p, n, _t([[6.0, 6.0]]))[0]) == pytest.approx(0.0, abs=1e-12)
    assert float(stability_loss(p, n, _t([[3.0, 3.0]]))[0]) == pytest.approx(G - 6.0, abs=1e-9)


def test_loss_is_consistent_with_the_energy() -> None:
    # Per row, the distance of 0 from the row's interval is at most |row| at the optimum, so
    # L <= |y|_1 <= sqrt(6 E); and E = 0 forces L = 0.
    rng = np.random.default_rng(11)
    problems = [_random_problem(rng, 8) for _ in range(40)]
    p = np.stack([pr[0] for pr in problems])
    n = np.stack([pr[1] for pr in problems])
    f = np.stack([pr[2] for pr in problems])
    loss = stability_loss(_t(p), _t(n), _t(f)).numpy()
    energy = stability_energy_batch(p, n, f).energy
    assert (loss**2 <= 6.0 * energy + 1e-8).all()
    assert (loss[energy < 1e-10] < 1e-6).all()
    assert (energy > 1e-10).any() and (loss > 0).any()


def test_loss_mask_ignores_padded_points() -> None:
    p = _t([[[0, 0, -R], [0, 0, R]]])
    n = _t([[[0, 0, -1], [0, 0, 1]]])
    f = _t([[G / 2, 100.0]])
    masked = stability_loss(p, n, f, mask=torch.tensor([[True, False]]))
    alone = stability_loss(p[:, :1], n[:, :1], f[:, :1])
    assert float(masked[0]) == pytest.approx(float(alone[0]))


def test_loss_depends_on_the_frame_only_through_its_axes() -> None:
    # The paper's loss bounds each world axis of [a; alpha] separately (an axis-aligned box around
    # the reachable accelerations), so it is NOT invariant to arbitrary rotations of the scene; it
    # is invariant to rotations that map the axes onto themselves, e.g. 90 degrees about gravity.
    rng = np.random.default_rng(13)
    p, n, f = _random_problem(rng, 12)
    g = np.array([0.0, 0.0, -G])
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

    def loss(rot: np.ndarray) -> float:
        return float(
            stability_loss(
                _t((p @ rot.T)[None]), _t((n @ rot.T)[None]), _t(f[None]), gravity_mps2=_t(rot @ g)
            )[0]
        )

    assert loss(quarter) == pytest.approx(loss(np.eye(3)), rel=1e-9)
    assert loss(_rotation(rng)) != pytest.approx(loss(np.eye(3)), rel=1e-3)
