"""Force-closure energy with unknown normal forces: a convex QP (osqp).

The paper's stability energy (section "Modeling Stability with Forces") takes the normal forces F as
known and minimises ``|a|^2 + |alpha|^2`` over the friction coefficients gamma, delta in [-1, 1]. When
F is unknown too (a synthesizer has no force map yet), the friction ``mu F_i (gamma_i b_i + delta_i
t_i)`` is bilinear; with ``u_i = F_i gamma_i`` and ``v_i = F_i delta_i`` it becomes linear and the
pyramid ``|gamma_i|, |delta_i| <= 1`` becomes ``|u_i| <= F_i, |v_i| <= F_i``. So

    E = min_{F, u, v}  |a|^2 + |alpha|^2 + lambda |F|^2
        s.t. 0 <= F_i <= s_i F_max,  |u_i| <= F_i,  |v_i| <= F_i,
    [a; alpha] = sum_i [(-F_i n_i + mu (u_i b_i + v_i t_i)) / m ;
                        (p_i - c) x (-F_i n_i + mu (u_i b_i + v_i t_i)) / I] + [g; 0]

is a convex QP. ``n_i`` is the outward object normal (the hand pushes along -n), ``m`` = 1 kg,
``I = 0.4 m r^2``, ``lambda`` a small Tikhonov weight making the minimiser unique (the energy
reported excludes it). ``s_i in [0, 1]`` scales each contact's force bound (a contact's strength).

For gradients (:func:`energy_at_solution`): with the QP's solution held fixed the objective evaluated in
torch has, by Danskin's theorem, the gradient of the minimum with respect to contact positions,
normals and strengths, because the constraints do not depend on them (the strength enters as
``F_i = s_i F~_i`` with ``0 <= F~_i <= F_max``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from forcegrasp.model.gravity import check_gravity_mps2


@dataclass(frozen=True)
class ForceClosureResult:
    """Solution of one force-closure QP.

    Attributes:
        forces_n: (n,) normal forces, newtons (``s_i * F~_i``).
        gamma, delta: (n,) friction coefficients in [-1, 1] (0 where the force is 0).
        unit_forces: (n,) the QP's ``F~`` (forces before the strength scaling), newtons.
        u, v: (n,) the QP's tangential unknowns ``F~ gamma``, ``F~ delta``.
        energy: |a|^2 + |alpha|^2 at the solution, (m/s^2)^2 and (rad/s^2)^2.
        accel: (6,) [a (m/s^2), alpha (rad/s^2)].
        status: osqp's status string.
    """

    forces_n: np.ndarray
    gamma: np.ndarray
    delta: np.ndarray
    unit_forces: np.ndarray
    u: np.ndarray
    v: np.ndarray
    energy: float
    accel: np.ndarray
    status: str


def tangent_basis(normals: np.ndarray, gravity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents ``(b, t)`` with ``(b, t, n)`` right-handed and orthonormal.

    ``b = normalise(g x n)`` (so the pyramid turns with the scene and the energy is invariant to
    rotating contacts and gravity together, as in ``forcegrasp.model.stability``); where ``n`` is
    parallel to gravity, ``b = normalise(e x n)`` with ``e`` the world x axis (y if n is along x).
    The authors' code leaves the tangents unnormalised; here they are unit vectors.

    Args:
        normals: (n, 3) unit normals; gravity: (3,) (direction only).

    Returns:
        b, t: (n, 3) each.
    """
    n = np.asarray(normals, dtype=np.float64)
    g = np.asarray(gravity, dtype=np.float64).reshape(1, 3)
    g = g / max(float(np.linalg.norm(g)), 1e-300)
    b = np.cross(np.broadcast_to(g, n.shape), n)
    helper = np.where(
        np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]])
    )
    b_fallback = np.cross(helper, n)
    ok = np.linalg.norm(b, axis=1, keepdims=True) > 1e-6
    b = np.where(ok, b, b_fallback)
    b /= np.linalg.norm(b, axis=1, keepdims=True).clip(1e-12)
    t = np.cross(n, b)
    t /= np.linalg.norm(t, axis=1, keepdims=True).clip(1e-12)
    return b, t


def tangent_basis_torch(
    normals: torch.Tensor, gravity: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Torch twin of :func:`tangent_basis` (same rule), ``normals (..., 3)``, ``gravity (3,)``."""
    g = gravity / gravity.norm().clamp(min=1e-300)
    ex = torch.tensor([1.0, 0.0, 0.0], dtype=normals.dtype, device=normals.device)
    ey = torch.tensor([0.0, 1.0, 0.0], dtype=normals.dtype, device=normals.device)
    helper = torch.where((normals[..., :1].abs() < 0.9), ex, ey)
    b = torch.linalg.cross(g.expand_as(normals), normals)
    ok = b.detach().norm(dim=-1, keepdim=True) > 1e-6
    b = torch.where(ok, b, torch.linalg.cross(helper.expand_as(normals), normals))
    b = b / b.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    t = torch.linalg.cross(normals, b)
    t = t / t.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    return b, t


def _wrench_matrix(
    points: np.ndarray,
    normals: np.ndarray,
    strength: np.ndarray,
    com: np.ndarray,
    mu: float,
    mass: float,
    inertia: float,
    gravity: np.ndarray,
) -> np.ndarray:
    """(6, 3n) map from [F~, u, v] to [a; alpha] (without gravity)."""
    b, t = tangent_basis(normals, gravity)
    r = points - com
    cols = []
    for direction, scale in ((-normals, 1.0), (b, mu), (t, mu)):
        f = direction * (scale * strength)[:, None]  # (n, 3) force per unit unknown
        torque = np.cross(r, f)
        cols.append(np.concatenate([f.T / mass, torque.T / inertia], axis=0))
    return np.concatenate(cols, axis=1)


def force_closure_qp(
    points: np.ndarray,
    normals: np.ndarray,
    *,
    strength: np.ndarray | None = None,
    com: np.ndarray | None = None,
    gravity_mps2: np.ndarray | tuple[float, float, float] = (0.0, 0.0, -9.81),
    mu: float = 1.0,
    mass: float = 1.0,
    inertia: float | None = None,
    max_force_n: float = 20.0,
    force_reg: float = 1e-4,
    tol: float = 1e-8,
) -> ForceClosureResult:
    """Solve the force-closure QP for one set of contacts.

    Args:
        points: (n, 3) contact positions, metres (n may be 0: the object falls, E = |g|^2).
        normals: (n, 3) unit outward object normals.
        strength: (n,) in [0, 1], scales each contact's force bound (default 1).
        com: (3,) centre of mass (default the origin).
        gravity_mps2: (3,) gravitational acceleration, m/s^2 (``WeakGravityError`` under 2 m/s^2).
        mu: friction coefficient (the paper: 1).
        mass: kg (the protocol: 1).
        inertia: kg m^2 scalar; default ``0.4 m max|p - com|^2`` over the given points (the paper
            takes the max over all object points: pass it in to match).
        max_force_n: bound on each ``F~_i``, newtons.
        force_reg: Tikhonov weight lambda on ``F~`` (1/N^2 scaled into the energy's units).
        tol: osqp's absolute and relative tolerance (1e-6 is about 3 times faster than the default
            and enough to rank hands, ``assess.direction_energies``).
    """
    import osqp
    import scipy.sparse as sp

    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    n = p.shape[0]
    check_gravity_mps2(gravity_mps2)
    g = np.asarray(gravity_mps2, dtype=np.float64).reshape(3)
    c = np.zeros(3) if com is None else np.asarray(com, dtype=np.float64).reshape(3)
    if nrm.shape != p.shape:
        raise ValueError(f"normals {nrm.shape} must match points {p.shape}")
    if not (np.isfinite(p).all() and np.isfinite(nrm).all()):
        raise ValueError("points and normals must be finite")
    bvec = np.concatenate([g, np.zeros(3)])
    if n == 0:
        e = float(bvec @ bvec)
        z = np.zeros(0)
        return ForceClosureResult(z, z, z, z, z, z, e, bvec, "no contacts")
    s = np.ones(n) if strength is None else np.clip(np.asarray(strength, dtype=np.float64), 0, 1)
    if inertia is None:
        rmax = float(np.linalg.norm(p - c, axis=1).max())
        inertia = 0.4 * mass * max(rmax, 1e-3) ** 2
    a_mat = _wrench_matrix(p, nrm, s, c, mu, mass, float(inertia), g)
    reg = np.zeros(3 * n)
    reg[:n] = force_reg
    hess = 2.0 * (a_mat.T @ a_mat + np.diag(reg))
    q = 2.0 * a_mat.T @ bvec
    eye = sp.identity(n, format="csc")
    zero = sp.csc_matrix((n, n))
    cons = sp.vstack(
        [
            sp.hstack([eye, zero, zero]),  # 0 <= F~ <= Fmax
            sp.hstack([-eye, eye, zero]),  # u - F~ <= 0
            sp.hstack([eye, eye, zero]),  # u + F~ >= 0
            sp.hstack([-eye, zero, eye]),  # v - F~ <= 0
            sp.hstack([eye, zero, eye]),  # v + F~ >= 0
        ],
        format="csc",
    )
    inf = np.full(n, np.inf)
    lo = np.concatenate([np.zeros(n), -inf, np.zeros(n), -inf, np.zeros(n)])
    hi = np.concatenate([np.full(n, max_force_n), np.zeros(n), inf, np.zeros(n), inf])
    solver = osqp.OSQP()
    solver.setup(
        sp.csc_matrix(np.triu(hess)),
        q,
        cons,
        lo,
        hi,
        verbose=False,
        eps_abs=tol,
        eps_rel=tol,
        max_iter=4000,
        polishing=False,
    )
    res = solver.solve(raise_error=False)
    status = str(res.info.status)
    x = np.asarray(res.x, dtype=np.float64)
    if x is None or not np.isfinite(x).all():
        x = np.zeros(3 * n)
    f_unit = np.clip(x[:n], 0.0, max_force_n)
    u = np.clip(x[n : 2 * n], -f_unit, f_unit)
    v = np.clip(x[2 * n :], -f_unit, f_unit)
    x = np.concatenate([f_unit, u, v])
    acc = a_mat @ x + bvec
    with np.errstate(divide="ignore", invalid="ignore"):
        gamma = np.where(f_unit > 1e-12, u / f_unit, 0.0)
        delta = np.where(f_unit > 1e-12, v / f_unit, 0.0)
    return ForceClosureResult(
        forces_n=s * f_unit,
        gamma=gamma,
        delta=delta,
        unit_forces=f_unit,
        u=u,
        v=v,
        energy=float(acc @ acc),
        accel=acc,
        status=status,
    )


def energy_at_solution(
    points: torch.Tensor,
    normals: torch.Tensor,
    strength: torch.Tensor,
    sol: ForceClosureResult,
    *,
    com: torch.Tensor | None = None,
    gravity_mps2: tuple[float, float, float] | np.ndarray = (0.0, 0.0, -9.81),
    mu: float = 1.0,
    mass: float = 1.0,
    inertia: float = 1.0,
) -> torch.Tensor:
    """|a|^2 + |alpha|^2 in torch at a fixed QP solution; differentiable in points, normals, strength.

    Args:
        points: (n, 3) metres; normals: (n, 3) unit (renormalised here); strength: (n,) in [0, 1].
        sol: the solution of :func:`force_closure_qp` for (a detached copy of) these inputs.
        inertia: must be the value the QP used.

    Returns:
        () tensor, the energy.
    """
    dtype = points.dtype
    g = torch.as_tensor(
        np.asarray(gravity_mps2, dtype=np.float64), dtype=dtype, device=points.device
    )
    if points.shape[0] == 0:
        return (g * g).sum()
    nrm = normals / normals.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    b, t = tangent_basis_torch(nrm, g)
    f = torch.as_tensor(sol.unit_forces, dtype=dtype, device=points.device)
    u = torch.as_tensor(sol.u, dtype=dtype, device=points.device)
    v = torch.as_tensor(sol.v, dtype=dtype, device=points.device)
    force = strength[:, None] * (
        -f[:, None] * nrm + mu * (u[:, None] * b + v[:, None] * t)
    )  # (n, 3)
    c = torch.zeros(3, dtype=dtype, device=points.device) if com is None else com.to(dtype)
    torque = torch.linalg.cross(points - c, force)
    a = force.sum(0) / mass + g
    alpha = torque.sum(0) / inertia
    return (a * a).sum() + (alpha * alpha).sum()
