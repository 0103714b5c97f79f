"""Stability of an object under contact forces: the paper's section "Modeling Stability with Forces".

Contact ``i`` is a point ``p_i`` (metres) on the object surface with unit OUTWARD object normal ``n_i``
and a normal force magnitude ``F_i >= 0`` (newtons). The hand pushes along ``-n_i``; friction acts
in the tangent plane through the linearised (pyramid) cone ``mu F_i (gamma_i b_i + delta_i t_i)``,
``-1 <= gamma_i, delta_i <= 1``. Newton's second law and the angular-momentum law give

    a     = (sum_i (-F_i n_i + F_fi)) / m + g                   (m/s^2)
    alpha = (sum_i (p_i - p_CoM) x (-F_i n_i + F_fi)) / I       (rad/s^2)

and the stability energy is ``E = min_{gamma, delta in [-1, 1]} |a|^2 + |alpha|^2`` (the paper's
eq. ``stability_energy``; units mixed as in the paper: (m/s^2)^2 + (rad/s^2)^2). ``I`` defaults to the
paper's ball approximation ``0.4 m max_i |p_i - p_CoM|^2``.

Writing ``x = [gamma; delta]`` (2N,), the accelerations are affine in ``x``: ``[a; alpha] = A x + c``
with ``A`` (6, 2N) the friction columns and ``c`` (6,) the normal forces plus gravity (``wrench_system``).

Solvers:
- ``stability_energy``: one problem, solved exactly with OSQP (tight tolerances + solution polishing).
- ``stability_energy_batch``: many problems at once (padded, masked), a vectorised primal-dual
  interior-point method (Mehrotra predictor-corrector; dense equilibrated Newton solves up to 256
  variables, Woodbury through a 6x6 system beyond), followed by an active-set polish and a rigorous
  duality certificate on ``E - E*`` (``gap_bound``). Tests tie it to OSQP (1e-6 on the energy); on
  400 random problems (1-150 contacts, forces 1 mN-100 N, radii 1-20 cm) the largest difference
  measured was 7e-8. ``stability_energy_many`` pads lists of problems of different sizes.
- ``stability_loss``: the paper's differentiable interval-bound loss (eq. ``stability_loss``), torch.

Tangent basis: any orthonormal ``(b, t, n)`` is allowed by the paper. The authors' code did not
normalise the tangents (a bug: it scales the friction pyramid); here they are unit vectors, and they are
chosen from the gravity direction (``b = normalise(g x n)``, ``t = n x b``; falling back to the lever arm
``p - p_CoM`` and then a world axis when parallel) so that the energy is invariant under rotating the
whole scene together with gravity.

Gravity here is always ``gravity_mps2``, an acceleration in m/s^2 (``forcegrasp.model.gravity``
refuses one under 2 m/s^2, a mistaken unit direction, unless ``allow_weak_gravity``).

Length: this file is longer than the project's ~600 lines on purpose. It holds one equation and
its three solvers, which share the wrench system and the tangent basis and must stay in step (the
tests tie them to each other); the issue that split the big files (15) judged it cohesive.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch

from forcegrasp.model.gravity import STANDARD_GRAVITY_MPS2, check_gravity_mps2

GRAVITY = (0.0, 0.0, -STANDARD_GRAVITY_MPS2)
"""Default ``gravity_mps2``: the acceleration, m/s^2 (canonical object frame: gravity along -z)."""


@dataclass(frozen=True)
class StabilityResult:
    """Solution of the stability QP for one contact set.

    Attributes:
        energy: ``|a|^2 + |alpha|^2`` at the optimum, (m/s^2)^2 + (rad/s^2)^2.
        a: (3,) residual linear acceleration of the object, m/s^2.
        alpha: (3,) residual angular acceleration, rad/s^2.
        gamma: (N,) friction coefficient along ``b_i``, in [-1, 1].
        delta: (N,) friction coefficient along ``t_i``, in [-1, 1].
        solver: ``"osqp"``, ``"batched"`` or ``"none"`` (no contacts).
    """

    energy: float
    a: np.ndarray
    alpha: np.ndarray
    gamma: np.ndarray
    delta: np.ndarray
    solver: str = "osqp"


@dataclass(frozen=True)
class BatchStabilityResult:
    """Solutions of B stability problems padded to N contacts.

    Attributes:
        energy: (B,) energies, (m/s^2)^2 + (rad/s^2)^2.
        a: (B, 3) m/s^2.
        alpha: (B, 3) rad/s^2.
        gamma: (B, N) in [-1, 1] (0 where ``mask`` is False).
        delta: (B, N) in [-1, 1] (0 where ``mask`` is False).
        mask: (B, N) bool, which contacts are real.
        converged: (B,) bool, ``gap_bound <= 1e-7 + 1e-8 energy``.
        iterations: interior-point iterations used (the largest over the batch).
        gap_bound: (B,) rigorous bound on ``energy - E*`` from the dual (``energy_gap_bound``).
    """

    energy: np.ndarray
    a: np.ndarray
    alpha: np.ndarray
    gamma: np.ndarray
    delta: np.ndarray
    mask: np.ndarray
    converged: np.ndarray
    iterations: int
    gap_bound: np.ndarray

    def __len__(self) -> int:
        return int(self.energy.shape[0])

    def item(self, b: int) -> StabilityResult:
        """Problem ``b`` as a ``StabilityResult`` (only its real contacts)."""
        m = self.mask[b]
        return StabilityResult(
            energy=float(self.energy[b]),
            a=self.a[b].copy(),
            alpha=self.alpha[b].copy(),
            gamma=self.gamma[b][m].copy(),
            delta=self.delta[b][m].copy(),
            solver="batched",
        )


# ----------------------------------------------------------------------------------------------
# Geometry shared by the solvers and the loss
# ----------------------------------------------------------------------------------------------


def _unit_rows(v: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = n[..., 0] > eps
    return v / np.where(n > eps, n, 1.0), ok


def tangent_basis(
    normals: np.ndarray,
    points: np.ndarray,
    com: np.ndarray,
    gravity: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents ``(b, t)`` completing each unit normal to a right-handed basis ``(b, t, n)``.

    ``b = normalise(g x n)``; where ``n`` is parallel to gravity, ``b = normalise((p - com) x n)``;
    where that is degenerate too, ``b = normalise(e x n)`` with ``e`` the world axis least aligned
    with ``n``. ``t = n x b``. Rotating points, normals, com and gravity together rotates the basis
    with them (except in the doubly degenerate case), which makes the energy rotation invariant.

    Args:
        normals: (..., N, 3) unit normals.
        points: (..., N, 3) metres.
        com: (..., 3) metres (broadcast against the points).
        gravity: (..., 3) (only its direction is used).
    Returns:
        b, t: (..., N, 3) unit tangents.
    """
    n = np.asarray(normals, dtype=np.float64)
    g = np.broadcast_to(np.asarray(gravity, dtype=np.float64)[..., None, :], n.shape)
    lever = np.asarray(points, dtype=np.float64) - np.asarray(com, dtype=np.float64)[..., None, :]
    b, ok = _unit_rows(np.cross(g, n), 1e-6 * max(float(np.abs(g).max(initial=0.0)), 1e-300))
    scale = np.linalg.norm(lever, axis=-1, keepdims=True).max(initial=0.0)
    b2, ok2 = _unit_rows(np.cross(lever, n), 1e-6 * max(float(scale), 1e-300))
    axis = np.zeros_like(n)
    idx = np.argmin(np.abs(n), axis=-1)
    np.put_along_axis(axis, idx[..., None], 1.0, axis=-1)
    b3, _ = _unit_rows(np.cross(axis, n), 1e-12)
    b = np.where(ok[..., None], b, np.where(ok2[..., None], b2, b3))
    t = np.cross(n, b)
    return b, t


def default_inertia(
    points: np.ndarray, com: np.ndarray, mass: float, mask: np.ndarray | None = None
) -> np.ndarray:
    """The paper's ball approximation ``I = 0.4 m max_i |p_i - com|^2`` (kg m^2).

    Args:
        points: (..., N, 3) metres.
        com: (..., 3) metres.
        mass: kg.
        mask: (..., N) bool, which points count (all when None).
    Returns:
        (...,) moments of inertia (0 when there is no point).
    """
    p = np.asarray(points, dtype=np.float64)
    r2 = np.sum((p - np.asarray(com, dtype=np.float64)[..., None, :]) ** 2, axis=-1)
    if mask is not None:
        r2 = np.where(mask, r2, 0.0)
    return 0.4 * mass * r2.max(axis=-1, initial=0.0)


def _check_inputs(
    points: np.ndarray, normals: np.ndarray, forces: np.ndarray, batched: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    f = np.asarray(forces, dtype=np.float64)
    nd = 3 if batched else 2
    want = "(B, N, 3)" if batched else "(N, 3)"
    if p.ndim != nd or p.shape[-1] != 3:
        raise ValueError(f"points must have shape {want}, got {p.shape}")
    if n.shape != p.shape:
        raise ValueError(f"normals must have the shape of points {p.shape}, got {n.shape}")
    if f.shape != p.shape[:-1]:
        raise ValueError(f"forces must have shape {p.shape[:-1]}, got {f.shape}")
    if not (np.isfinite(p).all() and np.isfinite(n).all() and np.isfinite(f).all()):
        raise ValueError("points, normals and forces must be finite")
    if (f < 0).any():
        raise ValueError("normal forces must be >= 0 (newtons): the hand can only push")
    return p, n, f


def _normalise_normals(n: np.ndarray, f: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(n, axis=-1)
    bad = (norm < 1e-9) & (f > 0)
    if bad.any():
        raise ValueError("a contact with positive force has a zero-length normal")
    safe = np.where(norm[..., None] > 1e-9, n / np.maximum(norm, 1e-300)[..., None], 0.0)
    safe[..., 2] = np.where(norm > 1e-9, safe[..., 2], 1.0)
    return safe


def wrench_system(
    points: np.ndarray,
    normals: np.ndarray,
    forces: np.ndarray,
    com: np.ndarray,
    gravity_mps2: np.ndarray,
    mu: float,
    mass: float,
    inertia: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The affine map ``x = [gamma; delta] -> [a; alpha] = A x + c`` (the paper's eq. ``mat_acc``).

    Sign: the paper's matrix form writes ``N = [n_i^T ...]`` while its eq. ``acc`` has ``-F_i n_i``;
    with OUTWARD normals the hand pushes along ``-n_i``, so the normal part of ``c`` uses ``-n_i``
    (eq. ``acc``), which is what makes a contact under the object hold it up.

    Args:
        points: (..., N, 3) metres; normals: (..., N, 3) unit outward; forces: (..., N) newtons.
        com: (..., 3) metres; gravity_mps2: (..., 3) m/s^2; mu: friction coefficient; mass: kg;
        inertia: (...,) kg m^2 (a zero inertia is only allowed when every lever arm is zero).
    Returns:
        A: (..., 6, 2N), c: (..., 6). Rows 0-2 are m/s^2, rows 3-5 rad/s^2.
    """
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    f = np.asarray(forces, dtype=np.float64)
    com_ = np.asarray(com, dtype=np.float64)
    g = np.asarray(gravity_mps2, dtype=np.float64)
    inertia_ = np.asarray(inertia, dtype=np.float64)
    lever = p - com_[..., None, :]
    # A zero inertia only happens when all points sit on the CoM: then every torque is zero too.
    inv_i = np.where(inertia_ > 0, 1.0 / np.where(inertia_ > 0, inertia_, 1.0), 0.0)
    b, t = tangent_basis(n, p, com_, g)
    push = -f[..., None] * n  # (..., N, 3) newtons on the object
    c_lin = push.sum(axis=-2) / mass + np.broadcast_to(g, push.shape[:-2] + (3,))
    c_ang = np.cross(lever, push).sum(axis=-2) * inv_i[..., None]
    c = np.concatenate([c_lin, c_ang], axis=-1)
    fb = (mu * f)[..., None] * b
    ft = (mu * f)[..., None] * t
    col_lin = np.concatenate([fb, ft], axis=-2) / mass  # (..., 2N, 3)
    col_ang = np.cross(np.concatenate([lever, lever], axis=-2), np.concatenate([fb, ft], axis=-2))
    col_ang = col_ang * inv_i[..., None, None]
    a_mat = np.swapaxes(np.concatenate([col_lin, col_ang], axis=-1), -1, -2)  # (..., 6, 2N)
    return a_mat, c


# ----------------------------------------------------------------------------------------------
# Exact single-problem solver (OSQP)
# ----------------------------------------------------------------------------------------------


def _osqp_box_lsq(a_mat: np.ndarray, c: np.ndarray, eps: float) -> np.ndarray:
    """argmin_{x in [-1,1]^M} |A x + c|^2 with OSQP; variables z = [x; y], y = A x + c."""
    try:
        import osqp
        import scipy.sparse as sp
    except ImportError as e:  # pragma: no cover - both are server dependencies
        raise ImportError(
            "stability_energy needs osqp and scipy (pip install forcegrasp[server])"
        ) from e
    m = a_mat.shape[1]
    p_mat = sp.block_diag([sp.csc_matrix((m, m)), 2.0 * sp.identity(6)], format="csc")
    q = np.zeros(m + 6)
    cons = sp.vstack(
        [
            sp.hstack([sp.csc_matrix(a_mat), -sp.identity(6)]),
            sp.hstack([sp.identity(m), sp.csc_matrix((m, 6))]),
        ],
        format="csc",
    )
    lo = np.concatenate([-c, -np.ones(m)])
    hi = np.concatenate([-c, np.ones(m)])
    solver = osqp.OSQP()
    solver.setup(
        p_mat,
        q,
        cons,
        lo,
        hi,
        eps_abs=eps,
        eps_rel=eps,
        max_iter=200_000,
        polishing=True,
        polish_refine_iter=20,
        verbose=False,
    )
    res = solver.solve(raise_error=False)
    status = str(res.info.status).lower()
    if "solved" not in status or res.x is None or not np.isfinite(res.x).all():
        raise RuntimeError(f"OSQP failed on the stability QP: {res.info.status}")
    return np.clip(np.asarray(res.x[:m], dtype=np.float64), -1.0, 1.0)


def stability_energy(
    points: np.ndarray,
    normals: np.ndarray,
    forces: np.ndarray,
    com: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
    gravity_mps2: Sequence[float] | np.ndarray = GRAVITY,
    mu: float = 1.0,
    mass: float = 1.0,
    inertia: float | None = None,
    solver: Literal["osqp", "batched"] = "osqp",
    eps: float = 1e-10,
    allow_weak_gravity: bool = False,
) -> StabilityResult:
    """The paper's stability energy of one contact set, solved exactly.

    Args:
        points: (N, 3) contact points, metres (object frame).
        normals: (N, 3) unit outward object normals (normalised here); the hand pushes along -n.
        forces: (N,) normal force magnitudes, newtons, >= 0.
        com: (3,) centre of mass, metres.
        gravity_mps2: (3,) gravitational acceleration, m/s^2 (not a unit direction: a magnitude
            under 2 m/s^2 raises ``WeakGravityError`` unless ``allow_weak_gravity``).
        mu: friction coefficient (the paper: 1).
        mass: object mass, kg (the protocol: 1).
        inertia: moment of inertia, kg m^2; None: ``0.4 mass max_i |p_i - com|^2``.
        solver: ``"osqp"`` (exact, default) or ``"batched"`` (the interior-point solver).
        eps: OSQP's absolute and relative tolerance (before polishing).
        allow_weak_gravity: accept a ``gravity_mps2`` under 2 m/s^2.
    Returns:
        ``StabilityResult``. With no contact (N = 0, or all forces 0) ``E = |g|^2``.
    """
    p, n, f = _check_inputs(points, normals, forces, batched=False)
    if mass <= 0:
        raise ValueError(f"mass must be positive, got {mass}")
    if mu < 0:
        raise ValueError(f"mu must be >= 0, got {mu}")
    com_ = np.asarray(com, dtype=np.float64).reshape(3)
    check_gravity_mps2(gravity_mps2, allow_weak=allow_weak_gravity)
    g = np.asarray(gravity_mps2, dtype=np.float64).reshape(3)
    n = _normalise_normals(n, f)
    if solver == "batched":
        return stability_energy_batch(
            p[None], n[None], f[None], com=com_, gravity_mps2=g, mu=mu, mass=mass,
            inertia=None if inertia is None else np.array([inertia]), allow_weak_gravity=True,
        ).item(0)  # fmt: skip
    if solver != "osqp":
        raise ValueError(f"solver must be 'osqp' or 'batched', got {solver!r}")
    inertia_ = default_inertia(p, com_, mass) if inertia is None else float(inertia)
    if inertia is not None and inertia_ <= 0:
        raise ValueError(f"inertia must be positive, got {inertia}")
    a_mat, c = wrench_system(p, n, f, com_, g, mu, mass, np.asarray(inertia_))
    m = a_mat.shape[1]
    if m == 0 or not np.any(a_mat):
        x = np.zeros(m)
        used = "none" if m == 0 or not np.any(f) else "osqp"
    else:
        x = _osqp_box_lsq(a_mat, c, eps)
        used = "osqp"
    y = a_mat @ x + c
    k = len(f)
    return StabilityResult(
        energy=float(y @ y),
        a=y[:3].copy(),
        alpha=y[3:].copy(),
        gamma=x[:k].copy(),
        delta=x[k:].copy(),
        solver=used,
    )


# ----------------------------------------------------------------------------------------------
# Batched solver: primal-dual interior point with 6x6 Woodbury solves, then an active-set polish
# ----------------------------------------------------------------------------------------------


def energy_gap_bound(
    a_mat: np.ndarray, c: np.ndarray, x: np.ndarray, live: np.ndarray | None = None
) -> np.ndarray:
    """A rigorous upper bound on ``E(x) - E*`` for a feasible ``x`` (duality certificate).

    The dual of ``min_{|x|<=1} 0.5 |Ax + c|^2`` is ``max_l l.c - 0.5 |l|^2 - |A^T l|_1``; at
    ``l = y = Ax + c`` the primal-dual gap is ``sum_j |g_j| + x_j g_j`` with ``g = A^T y``, so
    ``E(x) - E* <= 2 sum_j (|g_j| + x_j g_j)``.

    Args: a_mat (..., 6, M); c (..., 6); x (..., M) in [-1, 1]; live (..., M) columns in use.
    Returns: (...,) bound in energy units.
    """
    y = np.einsum("...km,...m->...k", a_mat, x) + c
    g = np.einsum("...km,...k->...m", a_mat, y)
    terms = np.abs(g) + np.clip(x, -1.0, 1.0) * g
    if live is not None:
        terms = terms * live
    return 2.0 * terms.sum(axis=-1)


_DIRECT_MAX = 256
"""Largest number of variables (2 x contacts) for which the Newton systems are solved densely."""


def _newton_solver(a_: np.ndarray, dmat: np.ndarray, lv: np.ndarray):
    """A solver for ``(A^T A + diag(dmat)) dx = rhs`` on the live columns (dead ones get dx = 0).

    Up to ``_DIRECT_MAX`` variables: dense, Jacobi-equilibrated solves (stable as the interior point
    drives ``dmat`` to 0 on free and to infinity on active variables). Beyond: Woodbury through a
    6x6 system, with two steps of iterative refinement against the exact operator.

    Args: a_ (b, 6, M); dmat (b, M) > 0; lv (b, M) 0/1 live mask. Returns: ``solve(rhs (b, M))``.
    """
    m = a_.shape[-1]
    if m <= _DIRECT_MAX:
        k = np.matmul(np.swapaxes(a_, 1, 2), a_)
        diag = np.where(lv > 0, dmat, 1.0)
        k = k * lv[:, :, None] * lv[:, None, :]
        k[:, np.arange(m), np.arange(m)] += diag
        sc = 1.0 / np.sqrt(np.einsum("bmm->bm", k))
        k = k * sc[:, :, None] * sc[:, None, :]

        def solve_direct(rhs: np.ndarray) -> np.ndarray:
            u = np.linalg.solve(k, (rhs * lv * sc)[..., None])[..., 0]
            return u * sc * lv

        return solve_direct
    dinv = lv / dmat
    ad = a_ * dinv[:, None, :]
    small_inv = np.linalg.inv(np.eye(6)[None] + np.einsum("bkm,bjm->bkj", ad, a_))

    def woodbury(rhs: np.ndarray) -> np.ndarray:
        # (A^T A + D)^-1 = D^-1 - D^-1 A^T (I + A D^-1 A^T)^-1 A D^-1
        w = np.einsum("bkj,bj->bk", small_inv, np.einsum("bkm,bm->bk", ad, rhs))
        return dinv * rhs - np.einsum("bkm,bk->bm", ad, w)

    def solve_woodbury(rhs: np.ndarray) -> np.ndarray:
        rhs = rhs * lv
        dx = woodbury(rhs)
        for _ in range(2):
            kdx = np.einsum("bkm,bk->bm", a_, np.einsum("bkm,bm->bk", a_, dx)) + dmat * dx
            dx = dx + woodbury(rhs - kdx * lv)
        return dx

    return solve_woodbury


def _max_step(v: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """Largest step in [0, inf) keeping ``v + step dv >= 0`` per problem (rows of (B, M))."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(dv < 0, -v / dv, np.inf)
    return ratio.min(axis=-1, initial=np.inf)


def _ipm_direction(
    solve: Callable[[np.ndarray], np.ndarray],
    rd: np.ndarray,
    r1: np.ndarray,
    r2: np.ndarray,
    s1: np.ndarray,
    s2: np.ndarray,
    z1: np.ndarray,
    z2: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One Newton direction of the box-LSQ KKT system (the predictor's and the corrector's).

    Args (b, M): dual residual ``rd``, complementarity residuals ``r1``, ``r2``, slacks ``s1``,
    ``s2``, duals ``z1``, ``z2``; ``solve`` from ``_newton_solver``. Returns dx, dz1, dz2 (b, M)
    and the largest step (b,) keeping slacks and duals non-negative (``s2`` moves by ``-dx``).
    """
    dx = solve(-rd - r1 / s1 + r2 / s2)
    dz1 = (-r1 - z1 * dx) / s1
    dz2 = (-r2 + z2 * dx) / s2
    step = np.minimum(
        np.minimum(_max_step(s1, dx), _max_step(s2, -dx)),
        np.minimum(_max_step(z1, dz1), _max_step(z2, dz2)),
    )
    return dx, dz1, dz2, step


def _box_lsq_ipm(
    a_mat: np.ndarray, c: np.ndarray, live: np.ndarray, tol: float, max_iter: int
) -> tuple[np.ndarray, int]:
    """argmin over x in [-1, 1]^M of 0.5 |A x + c|^2 for a batch: A (B, 6, M), c (B, 6).

    Mehrotra predictor-corrector on the KKT system with slacks s1 = 1 + x, s2 = 1 - x and duals
    z1, z2 >= 0; stops on a rigorous duality certificate, returns the best iterate. The Newton matrix A^T A + diag(D) is inverted by Woodbury through a 6x6 system.
    Columns that are not ``live`` (B, M) (zero force, padding) are held at x = 0 and left out.
    A tiny primal regularisation ``reg`` keeps the Newton matrix invertible where the problem is
    degenerate (more free variables than the 6 rows); the residuals stay exact, so it only
    perturbs the search direction, not the solution.
    Returns x (B, M) (the best-certified iterate), iterations.
    """
    bsz, _, m = a_mat.shape
    x = np.zeros((bsz, m))
    livef = live.astype(np.float64)
    nlive = np.maximum(livef.sum(axis=-1), 1.0)
    # Scale the starting duals to the problem so that early iterations are well balanced.
    col2 = np.sum(a_mat * a_mat, axis=1)  # (B, M) squared column norms
    scale = np.maximum(np.abs(np.einsum("bkm,bk->bm", a_mat, c)).max(axis=-1, initial=0.0), 1.0)
    reg = 1e-10 * np.maximum(col2.max(axis=-1, initial=0.0), 1.0)
    z1 = np.repeat(scale[:, None], m, axis=1) * livef
    z2 = z1.copy()
    # The slacks are iterates of their own (s1 = 1 + x, s2 = 1 - x hold by linearity of the steps):
    # recomputing them from x would round to 0 when x reaches a bound.
    sl1 = np.ones((bsz, m))
    sl2 = np.ones((bsz, m))
    best_c = np.full(bsz, np.inf)
    best_x = np.zeros((bsz, m))
    stale = np.zeros(bsz, dtype=np.int64)
    active = np.ones(bsz, dtype=bool)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - the count is returned
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            it -= 1
            break
        a_, lv, nl, rg = a_mat[idx], livef[idx], nlive[idx], reg[idx]
        xa, z1a, z2a, s1, s2 = x[idx], z1[idx], z2[idx], sl1[idx], sl2[idx]
        y = np.einsum("bkm,bm->bk", a_, xa) + c[idx]
        grad = np.einsum("bkm,bk->bm", a_, y)
        rd = (grad - z1a + z2a) * lv
        comp = (s1 * z1a + s2 * z2a) * lv
        # Certificate: with lambda = y, the dual value y.c - |y|^2/2 - |A^T y|_1 is a lower bound of
        # min 0.5|Ax + c|^2, so cert = sum_j |g_j| + x_j g_j >= f(x) - f* (g = A^T y). Rigorous.
        energy = np.sum(y * y, axis=-1)
        cert = 2.0 * np.sum((np.abs(grad) + np.clip(xa, -1, 1) * grad) * lv, axis=-1)
        better = cert < best_c[idx]
        best_c[idx[better]] = cert[better]
        best_x[idx[better]] = np.clip(xa[better], -1.0, 1.0)
        stale[idx] = np.where(better, 0, stale[idx] + 1)
        # Done when certified, or when the certificate stopped improving (round-off floor: the
        # Newton systems get ill-conditioned once duals of active bounds grow large).
        done = (cert <= tol * (1.0 + energy)) | (stale[idx] >= 3)
        if done.any():
            active[idx[done]] = False
            keep = ~done
            if not keep.any():
                continue
            idx, a_, xa, z1a, z2a = idx[keep], a_[keep], xa[keep], z1a[keep], z2a[keep]
            rd, s1, s2, comp = rd[keep], s1[keep], s2[keep], comp[keep]
            lv, nl, rg = lv[keep], nl[keep], rg[keep]
        mu_c = comp.sum(axis=-1) / nl
        dmat = z1a / s1 + z2a / s2 + rg[:, None]  # (b, M) barrier Hessian (+ regularisation)
        solve = _newton_solver(a_, dmat, lv)

        # Predictor (affine scaling) step.
        r1, r2 = s1 * z1a, s2 * z2a
        dx, dz1, dz2, step = _ipm_direction(solve, rd, r1, r2, s1, s2, z1a, z2a)
        step = np.minimum(step, 1.0)[:, None]
        mu_aff = (
            ((s1 + step * dx) * (z1a + step * dz1) + (s2 - step * dx) * (z2a + step * dz2)) * lv
        ).sum(-1) / nl
        sigma = np.clip(mu_aff / np.maximum(mu_c, 1e-300), 0.0, 1.0) ** 3
        # Corrector step.
        r1 = (s1 * z1a + dx * dz1 - (sigma * mu_c)[:, None]) * lv
        r2 = (s2 * z2a - dx * dz2 - (sigma * mu_c)[:, None]) * lv
        dx, dz1, dz2, step = _ipm_direction(solve, rd, r1, r2, s1, s2, z1a, z2a)
        step = np.minimum(0.99 * step, 1.0)[:, None]
        x[idx] = xa + step * dx
        sl1[idx] = s1 + step * dx
        sl2[idx] = s2 - step * dx
        z1[idx] = z1a + step * dz1
        z2[idx] = z2a + step * dz2
    return best_x, it


def _polish(a_mat: np.ndarray, c: np.ndarray, x: np.ndarray, live: np.ndarray) -> np.ndarray:
    """Active-set polish of interior-point solutions.

    For several closeness thresholds, the variables near a bound whose gradient pushes into it are
    fixed there and the free ones take the least-norm correction from the interior-point values
    that solves their least-squares problem (``x_F += -A_F^+ r``). Among the candidates that stay in
    the box, the one with the smallest duality certificate wins (the input itself is a candidate).

    Args: a_mat (B, 6, M); c (B, 6); x (B, M) interior-point solution; live (B, M) columns in use.
    Returns: (B, M) polished x.
    """
    best = x
    best_b = energy_gap_bound(a_mat, c, x, live)
    y = np.einsum("bkm,bm->bk", a_mat, x) + c
    grad = np.einsum("bkm,bk->bm", a_mat, y)
    for thr in (1e-2, 1e-4, 1e-6, 1e-9):
        at_lo = live & (x < -1 + thr) & (grad > 0)
        at_hi = live & (x > 1 - thr) & (grad < 0)
        free = live & ~at_lo & ~at_hi
        base = np.where(at_lo, -1.0, np.where(at_hi, 1.0, np.where(free, x, 0.0)))
        a_free = a_mat * free[:, None, :]
        r = np.einsum("bkm,bm->bk", a_mat, base) + c
        w = np.einsum("bkm,bjm->bkj", a_free, a_free)
        # Least-norm correction: A_F^+ = A_F^T (A_F A_F^T)^+ (holds for rank-deficient A_F too).
        corr = -np.einsum("bkm,bk->bm", a_free, np.einsum("bkj,bj->bk", np.linalg.pinv(w), r))
        cand = base + corr
        feasible = (np.abs(cand) <= 1.0 + 1e-12).all(axis=-1)
        cand = np.clip(cand, -1.0, 1.0)
        bnd = energy_gap_bound(a_mat, c, cand, live)
        take = feasible & (bnd < best_b)
        best = np.where(take[:, None], cand, best)
        best_b = np.where(take, bnd, best_b)
    return best


def stability_energy_batch(
    points: np.ndarray,
    normals: np.ndarray,
    forces: np.ndarray,
    mask: np.ndarray | None = None,
    com: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
    gravity_mps2: Sequence[float] | np.ndarray = GRAVITY,
    mu: float = 1.0,
    mass: float = 1.0,
    inertia: float | np.ndarray | None = None,
    tol: float = 1e-10,
    max_iter: int = 60,
    allow_weak_gravity: bool = False,
) -> BatchStabilityResult:
    """The stability energy of B contact sets at once (vectorised interior-point method).

    Args:
        points: (B, N, 3) metres, padded; normals: (B, N, 3) unit outward; forces: (B, N) newtons.
        mask: (B, N) bool, real contacts (None: all). Padded entries are ignored.
        com: (3,) or (B, 3) metres. gravity_mps2: (3,) or (B, 3) m/s^2 (see ``stability_energy``).
        mu, mass: as in ``stability_energy``.
        inertia: scalar or (B,) kg m^2; None: the ball approximation over each problem's real points.
        tol: stop when the dual certificate bounds ``E - E*`` by ``tol (1 + E)``.
        max_iter: interior-point iteration cap (10-25 are typical); the best iterate is returned.
    Returns:
        ``BatchStabilityResult``; energies agree with ``stability_energy`` (OSQP) to 1e-6 or better.
    """
    p, n, f = _check_inputs(points, normals, forces, batched=True)
    bsz, npts, _ = p.shape
    if mass <= 0:
        raise ValueError(f"mass must be positive, got {mass}")
    if mu < 0:
        raise ValueError(f"mu must be >= 0, got {mu}")
    m_ = np.ones((bsz, npts), dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    if m_.shape != (bsz, npts):
        raise ValueError(f"mask must have shape {(bsz, npts)}, got {m_.shape}")
    f = np.where(m_, f, 0.0)
    n = _normalise_normals(np.where(m_[..., None], n, 0.0), f)
    com_ = np.broadcast_to(np.asarray(com, dtype=np.float64), (bsz, 3))
    check_gravity_mps2(gravity_mps2, allow_weak=allow_weak_gravity)
    g = np.broadcast_to(np.asarray(gravity_mps2, dtype=np.float64), (bsz, 3))
    if inertia is None:
        inertia_ = default_inertia(p, com_, mass, m_)
    else:
        inertia_ = np.broadcast_to(np.asarray(inertia, dtype=np.float64), (bsz,)).copy()
        if (inertia_ <= 0).any():
            raise ValueError("inertia must be positive")
    a_mat, c = wrench_system(p, n, f, com_, g, mu, mass, inertia_)
    live = np.concatenate([m_ & (f > 0), m_ & (f > 0)], axis=-1)
    if npts == 0:
        x = np.zeros((bsz, 0))
        iters = 0
    else:
        x, iters = _box_lsq_ipm(a_mat, c, live, tol, max_iter)
        x = _polish(a_mat, c, x, live)
        x = np.where(live, x, 0.0)
    y = np.einsum("bkm,bm->bk", a_mat, x) + c
    bound = energy_gap_bound(a_mat, c, x, live)
    energy = np.sum(y * y, axis=-1)
    conv = bound <= 1e-7 + 1e-8 * energy
    return BatchStabilityResult(
        energy=energy,
        a=y[:, :3].copy(),
        alpha=y[:, 3:].copy(),
        gamma=x[:, :npts].copy(),
        delta=x[:, npts:].copy(),
        mask=m_.copy(),
        converged=conv,
        iterations=iters,
        gap_bound=bound,
    )


def stability_energy_many(
    problems: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
    com: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
    gravity_mps2: Sequence[float] | np.ndarray = GRAVITY,
    mu: float = 1.0,
    mass: float = 1.0,
    inertia: float | np.ndarray | None = None,
    allow_weak_gravity: bool = False,
) -> BatchStabilityResult:
    """``stability_energy_batch`` over a list of ``(points (N_k, 3), normals (N_k, 3), forces (N_k,))``
    of different sizes. Problems are grouped by size (powers of two) so that padding stays small;
    the result is padded to the largest size, in the input order."""
    bsz = len(problems)
    npts = max((len(pr[2]) for pr in problems), default=0)
    groups = _size_groups([len(pr[2]) for pr in problems])
    if bsz > 1 and len(np.unique(groups)) > 1:
        parts = {int(gk): np.nonzero(groups == gk)[0] for gk in np.unique(groups)}
        res = {
            gk: stability_energy_many(
                [problems[int(i)] for i in ids], com=com, gravity_mps2=gravity_mps2, mu=mu, mass=mass,
                allow_weak_gravity=allow_weak_gravity,
                inertia=inertia if inertia is None or np.ndim(inertia) == 0
                else np.asarray(inertia)[ids],
            )
            for gk, ids in parts.items()
        }  # fmt: skip
        out = {
            "energy": np.zeros(bsz), "a": np.zeros((bsz, 3)), "alpha": np.zeros((bsz, 3)),
            "gamma": np.zeros((bsz, npts)), "delta": np.zeros((bsz, npts)),
            "mask": np.zeros((bsz, npts), dtype=bool), "converged": np.zeros(bsz, dtype=bool),
            "gap_bound": np.zeros(bsz),
        }  # fmt: skip
        for gk, ids in parts.items():
            r = res[gk]
            w = r.gamma.shape[1]
            for name in ("energy", "a", "alpha", "converged", "gap_bound"):
                out[name][ids] = getattr(r, name)
            for name in ("gamma", "delta", "mask"):
                out[name][ids, :w] = getattr(r, name)
        return BatchStabilityResult(
            iterations=max(r.iterations for r in res.values()),
            **out,  # type: ignore[arg-type]
        )
    return stability_energy_batch(
        *_padded(problems, npts),
        com=com,
        gravity_mps2=gravity_mps2,
        mu=mu,
        mass=mass,
        inertia=inertia,
        allow_weak_gravity=allow_weak_gravity,
    )


def _padded(
    problems: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]], width: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``problems`` padded to ``width`` contacts: points, normals (B, width, 3), forces and mask
    (B, width); padded contacts have zero force and normal +z."""
    bsz = len(problems)
    p = np.zeros((bsz, width, 3))
    n = np.zeros((bsz, width, 3))
    n[..., 2] = 1.0
    f = np.zeros((bsz, width))
    mask = np.zeros((bsz, width), dtype=bool)
    for k, (pk, nk, fk) in enumerate(problems):
        m = len(fk)
        p[k, :m], n[k, :m], f[k, :m], mask[k, :m] = pk, nk, fk, True
    return p, n, f, mask


def _size_groups(sizes: Sequence[int] | np.ndarray) -> np.ndarray:
    """(B,) the size group of each contact count: counts up to the same power of two share one
    (``stability_energy_many`` solves each group in its own batch)."""
    s = np.asarray(sizes, dtype=np.int64)
    return np.ceil(np.log2(np.maximum(s, 1))).astype(np.int64)


def padded_widths(sizes: Sequence[int] | np.ndarray) -> np.ndarray:
    """(B,) the width each problem of one ``stability_energy_many`` call of these contact counts
    is padded to: the largest count among the call's problems in its size group (counts up to the
    same power of two)."""
    s = np.asarray(sizes, dtype=np.int64)
    groups = _size_groups(s)
    out = np.zeros_like(s)
    for gk in np.unique(groups):
        ids = groups == gk
        out[ids] = s[ids].max()
    return out


def stability_energies_of_calls(
    calls: Sequence[Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]]],
    inertia: float,
    com: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
    gravity_mps2: Sequence[float] | np.ndarray = GRAVITY,
    mu: float = 1.0,
    mass: float = 1.0,
    allow_weak_gravity: bool = False,
) -> list[np.ndarray]:
    """The energies that ``stability_energy_many`` gives each list of ``calls`` (one (K_i,) array
    per list), with every problem of the same padded width (``padded_widths`` within its own
    list) solved in one batch, so many small calls cost a few large ones. The solver treats each
    problem of a batch on its own, so the energies are those of the separate calls, bit for bit.
    ``inertia`` (kg m^2) is shared by all; the other arguments are ``stability_energy``'s."""
    flat = [pr for call in calls for pr in call]
    widths = np.concatenate(
        [padded_widths([len(pr[2]) for pr in call]) for call in calls if len(call)]
        or [np.zeros(0, dtype=np.int64)]
    )
    energy = np.zeros(len(flat))
    for w in np.unique(widths):
        ids = np.flatnonzero(widths == w)
        # problems of one padded width: a single size group, padded to ``w`` as in their own calls
        res = stability_energy_many(
            [flat[i] for i in ids], com=com, gravity_mps2=gravity_mps2, mu=mu, mass=mass,
            inertia=inertia, allow_weak_gravity=allow_weak_gravity,
        )  # fmt: skip
        energy[ids] = res.energy
    ends = np.cumsum([len(call) for call in calls])
    return np.split(energy, ends[:-1]) if len(calls) else []


# ----------------------------------------------------------------------------------------------
# Differentiable loss (torch)
# ----------------------------------------------------------------------------------------------


def _tangent_basis_torch(
    n: torch.Tensor, lever: torch.Tensor, g: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Torch twin of ``tangent_basis``: n, lever (B, N, 3), g (B, 3) -> b, t (B, N, 3)."""

    def unit(v: torch.Tensor, eps: float) -> tuple[torch.Tensor, torch.Tensor]:
        norm = v.norm(dim=-1, keepdim=True)
        ok = norm > eps
        return v / torch.where(ok, norm, torch.ones_like(norm)), ok

    gscale = float(g.abs().max()) if g.numel() else 1.0
    b1, ok1 = unit(torch.cross(g[:, None, :].expand_as(n), n, dim=-1), 1e-6 * max(gscale, 1e-300))
    lscale = float(lever.norm(dim=-1).max()) if lever.numel() else 1.0
    b2, ok2 = unit(torch.cross(lever, n, dim=-1), 1e-6 * max(lscale, 1e-300))
    axis = torch.nn.functional.one_hot(n.abs().argmin(dim=-1), 3).to(n.dtype)
    b3, _ = unit(torch.cross(axis, n, dim=-1), 1e-12)
    b = torch.where(ok1, b1, torch.where(ok2, b2, b3))
    return b, torch.cross(n, b, dim=-1)


def stability_loss(
    points: torch.Tensor,
    normals: torch.Tensor,
    forces: torch.Tensor,
    com: torch.Tensor | Sequence[float] = (0.0, 0.0, 0.0),
    gravity_mps2: torch.Tensor | Sequence[float] = GRAVITY,
    mu: float = 1.0,
    mass: float = 1.0,
    inertia: torch.Tensor | float | None = None,
    mask: torch.Tensor | None = None,
    form: Literal["paper", "log"] = "paper",
    allow_weak_gravity: bool = False,
) -> torch.Tensor:
    """The paper's differentiable stability loss (eq. ``stability_loss``), batched.

    Each of the six acceleration components ``[a; alpha]_k = c_k + sum_i A_ki x_i`` ranges, over the
    friction box, within ``[c_k - w_k, c_k + w_k]`` with ``w_k = sum_i mu (|B_ki| + |T_ki|) F_i``. The
    loss punishes 0 lying outside that interval:
    ``L = sum_k relu(c_k - w_k) + relu(-(c_k + w_k))``
    (= ``1^T max{(N - F_fric) F + [g; 0], 0} - 1^T min{(N + F_fric) F + [g; 0], 0}`` in the paper's
    notation, with the hand pushing along -n). ``form="log"`` returns ``log(1 + L)``: the authors'
    training code applies that (with weight 2); the paper writes the raw form (the default here).
    In training, the paper substitutes ``F = F_hat * C_hat`` (the caller's job).

    Being a per-axis bound, the loss depends on the orientation of the frame (unlike the energy):
    it is invariant only to rotations mapping the world axes onto themselves. It is a relaxation:
    ``E = 0`` implies ``L = 0`` and ``L <= sqrt(6 E)``, not the converse.

    Args:
        points: (B, N, 3) metres. normals: (B, N, 3) unit outward. forces: (B, N) newtons (>= 0).
        com: (3,) or (B, 3) metres. gravity_mps2: (3,) or (B, 3) m/s^2 (see ``stability_energy``).
        mu, mass: friction coefficient, kg.
        inertia: scalar or (B,) kg m^2; None: ``0.4 mass max_i |p_i - com|^2`` over unmasked points
            (not differentiated).
        mask: (B, N) bool or float weights, which points count (None: all).
        form: ``"paper"`` or ``"log"``.
    Returns:
        (B,) loss, in m/s^2 + rad/s^2 (``"paper"``), differentiable w.r.t. forces (and points).
    """
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f"points must have shape (B, N, 3), got {tuple(points.shape)}")
    if normals.shape != points.shape or forces.shape != points.shape[:-1]:
        raise ValueError("normals must be (B, N, 3) and forces (B, N) like points")
    if form not in ("paper", "log"):
        raise ValueError(f"form must be 'paper' or 'log', got {form!r}")
    dt, dev = points.dtype, points.device
    bsz = points.shape[0]
    com_t = torch.as_tensor(com, dtype=dt, device=dev).expand(bsz, 3)
    check_gravity_mps2(gravity_mps2, allow_weak=allow_weak_gravity)
    g = torch.as_tensor(gravity_mps2, dtype=dt, device=dev).expand(bsz, 3)
    f = forces if mask is None else forces * mask.to(dt)
    n = normals / normals.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    lever = points - com_t[:, None, :]
    if inertia is None:
        r2 = (lever.detach() ** 2).sum(-1)
        if mask is not None:
            r2 = r2 * (mask.to(dt) > 0)
        inertia_t = 0.4 * mass * r2.amax(dim=-1) if r2.shape[-1] else torch.zeros(bsz, dtype=dt)
    else:
        inertia_t = torch.as_tensor(inertia, dtype=dt, device=dev).expand(bsz)
    inv_i = torch.where(
        inertia_t > 0, 1.0 / inertia_t.clamp_min(1e-300), torch.zeros_like(inertia_t)
    )
    b, t = _tangent_basis_torch(n.detach(), lever.detach(), g)
    push = -f[..., None] * n
    c_lin = push.sum(1) / mass + g
    c_ang = torch.cross(lever, push, dim=-1).sum(1) * inv_i[:, None]
    mf = (mu * f)[..., None]
    w_lin = (mf * (b.abs() + t.abs())).sum(1) / mass
    w_ang = (mf * (torch.cross(lever, b, dim=-1).abs() + torch.cross(lever, t, dim=-1).abs())).sum(
        1
    ) * inv_i[:, None]
    centre = torch.cat([c_lin, c_ang], dim=-1)
    width = torch.cat([w_lin, w_ang], dim=-1)
    loss = (torch.relu(centre - width) + torch.relu(-(centre + width))).sum(-1)
    return torch.log1p(loss) if form == "log" else loss
