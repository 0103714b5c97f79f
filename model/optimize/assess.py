"""Assessment of synthesized hands without a simulator: per-part contacts, the force-closure QP,
penetration, and the contact / part / force maps.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from forcegrasp.model.hand.constants import NUM_PARTS
from forcegrasp.model.hand.types import HandOutput
from forcegrasp.model.objects.sdf import exact_sdf
from forcegrasp.model.objects.types import GraspObject
from forcegrasp.model.optimize import losses as L
from forcegrasp.model.optimize.config import SynthConfig
from forcegrasp.model.optimize.force_closure import ForceClosureResult, force_closure_qp
from forcegrasp.model.optimize.grip import enclosure, sdf_normals, squeeze_balance


def soft_part_contacts(
    per_part: torch.Tensor, points: torch.Tensor, normals: torch.Tensor, tau_m: float = 0.003
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per hand part: a soft contact point, normal and strength on the object.

    Args:
        per_part: (B, N, 16) object point to part distances, metres.
        points, normals: (N, 3) object samples and unit outward normals.

    Returns:
        p: (B, 16, 3) softmin-weighted contact points; n: (B, 16, 3) unit normals;
        strength: (B, 16) in [0, 1]: 1 within 2 mm of the surface, 0 beyond 1 cm, linear between;
        dmin: (B, 16) metres.
    """
    w = torch.softmax(-per_part / tau_m, dim=1)  # over points
    p = torch.einsum("bnh,nk->bhk", w, points)
    n = torch.einsum("bnh,nk->bhk", w, normals)
    n = n / n.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    dmin = per_part.min(dim=1).values
    strength = (1.0 - torch.relu(dmin - 0.002) / 0.008).clamp(0.0, 1.0)
    return p, n, strength, dmin


def pads_oppose(
    dmin: np.ndarray, normals: np.ndarray, contact_m: float, max_cos: float = 0.0
) -> bool:
    """The thumb pad and some finger pad both within ``contact_m`` of the surface with contact
    normals whose cosine is below ``max_cos`` (0: more than 90 degrees apart) (``dmin`` (16,)
    metres, ``normals`` (16, 3))."""
    from forcegrasp.model.optimize.grip import FINGER_PADS, THUMB_PAD

    if dmin[THUMB_PAD] >= contact_m:
        return False
    nt = normals[THUMB_PAD]
    return any(dmin[h] < contact_m and float(nt @ normals[h]) < max_cos for h in FINGER_PADS)


def is_tray(
    vertices: torch.Tensor, joints: torch.Tensor, parts: torch.Tensor, g_unit: np.ndarray
) -> bool:
    """A tray pose: palm centroid below the centre of mass (the origin) and the palm facing within
    60 degrees of up (``-g_unit``); ``forcegrasp.model.evaluate.humanlike`` defines it the same."""
    from forcegrasp.model.evaluate.humanlike import TRAY_MAX_ANGLE_DEG, palm_normal

    up = -np.asarray(g_unit, dtype=np.float64)
    v = vertices.detach().double().numpy()
    palm = v[parts.numpy() == 0].mean(0)
    n = palm_normal(joints.detach().double().numpy())
    return bool(palm @ up < 0.0 and n @ up >= np.cos(np.radians(TRAY_MAX_ANGLE_DEG)))


def solve_contacts(
    p: np.ndarray,
    n: np.ndarray,
    s: np.ndarray,
    active: np.ndarray,
    g: np.ndarray,
    cfg: SynthConfig,
    inertia: float,
    tol: float = 1e-8,
) -> tuple[ForceClosureResult, np.ndarray]:
    """The force-closure QP (``force_closure_qp``) on the ``active`` (16,) bool parts of ``p``,
    ``n`` (16, 3) and strengths ``s`` (16,), gravity ``g`` (3,) m/s^2, with ``cfg``'s friction, mass,
    force bound and regularisation; returns the solution and the active parts' indices."""
    idx = np.flatnonzero(active)
    sol = force_closure_qp(
        p[idx],
        n[idx],
        strength=s[idx],
        gravity_mps2=g,
        mu=cfg.mu,
        mass=cfg.mass_kg,
        inertia=inertia,
        max_force_n=cfg.max_part_force_n,
        force_reg=cfg.force_reg,
        tol=tol,
    )
    return sol, idx


RANKING_DIRECTIONS = 16
"""Gravity directions of ``direction_energies`` by default (``ranking_directions``). On the 240
training-object rotations of ``benchmarks/results/qp_ranking_trial`` that carry 32 directions, every
second and every fourth of them ranked the candidates as well as all 32."""

RANKING_QP_TOL = 1e-6
"""osqp's tolerance in ``direction_energies``: about 1.8 ms a solve against 5 ms at 1e-8."""


def ranking_directions(count: int = RANKING_DIRECTIONS) -> np.ndarray:
    """(count, 3) float64 unit directions spread over the sphere (``grip.sphere_directions``),
    turned by a fixed rotation (seed 0) so that none lies along an axis of the object's frame,
    the frame the evaluation's six directions are taken in."""
    from scipy.spatial.transform import Rotation

    from forcegrasp.model.optimize.grip import sphere_directions

    turn = Rotation.random(random_state=0).as_matrix()
    d = sphere_directions(count).double().numpy() @ turn.T
    return d / np.linalg.norm(d, axis=1, keepdims=True)  # unit in float64, not float32


def object_inertia(obj: GraspObject, cfg: SynthConfig) -> float:
    """The QP's scalar inertia of ``obj``, kg m^2: ``0.4 m r^2`` with ``r`` the largest distance of
    its points from the origin (the centre of mass), ``m`` = ``cfg.mass_kg``."""
    radius = float(np.linalg.norm(obj.points, axis=1).max())
    return 0.4 * cfg.mass_kg * radius**2


def direction_energies(
    obj: GraspObject,
    hand: HandOutput,
    directions: np.ndarray | None = None,
    cfg: SynthConfig | None = None,
    tol: float = RANKING_QP_TOL,
    progress: Callable[[float], None] | None = None,
) -> np.ndarray:
    """(B, D) force-closure QP energies of the B grasps of ``hand`` under gravity along each of
    ``directions`` (D, 3) unit, object frame (default ``ranking_directions()``), of magnitude
    ``cfg.gravity_mps2``; (m/s^2)^2, 0 where the grasp's contacts can hold the object.

    The contacts are those of ``assess_hands``: per part, the soft contact point and normal of the
    object points nearest to it, for the parts within ``cfg.contact_dist_m`` of the surface, with
    full strength (``contact_direction_energies``). ``progress`` gets the share of grasps done."""
    cfg = cfg or SynthConfig()
    obj_pts = torch.as_tensor(obj.points, dtype=torch.float32)
    obj_nrm = torch.as_tensor(obj.normals, dtype=torch.float32)
    with torch.no_grad():
        per_part, _ = L.part_distances(obj_pts, hand.vertices.detach().float(), hand.parts)
        cp, cn, _, dmin = soft_part_contacts(per_part, obj_pts, obj_nrm)
    inertia = object_inertia(obj, cfg)
    return contact_direction_energies(cp, cn, dmin, inertia, cfg, directions, tol, progress)


def contact_direction_energies(
    cp: torch.Tensor,
    cn: torch.Tensor,
    dmin: torch.Tensor,
    inertia: float,
    cfg: SynthConfig,
    directions: np.ndarray | None = None,
    tol: float = RANKING_QP_TOL,
    progress: Callable[[float], None] | None = None,
) -> np.ndarray:
    """``direction_energies`` from the soft part contacts of B grasps (``soft_part_contacts``:
    points ``cp`` (B, 16, 3), normals ``cn`` (B, 16, 3), distances ``dmin`` (B, 16) m); the parts
    within ``cfg.contact_dist_m`` take part. A grasp with no part in contact scores ``|g|^2`` in
    every direction (it holds nothing). Returns (B, D)."""
    dirs = ranking_directions() if directions is None else np.asarray(directions, np.float64)
    ones = np.ones(NUM_PARTS)
    out = np.zeros((cp.shape[0], len(dirs)))
    for b in range(cp.shape[0]):
        act = dmin[b].numpy() < cfg.contact_dist_m
        p, n = cp[b].double().numpy(), cn[b].double().numpy()
        for j, axis in enumerate(dirs):
            g = axis * cfg.gravity_mps2
            out[b, j] = solve_contacts(p, n, ones, act, g, cfg, inertia, tol)[0].energy
        if progress is not None:
            progress((b + 1) / cp.shape[0])
    return out


def _maps(
    obj: GraspObject, vertices: torch.Tensor, parts: torch.Tensor
) -> tuple[np.ndarray, np.ndarray]:
    """Contact likelihood and part maps (``forcegrasp.model.contact``'s rules) of one hand (V, 3)."""
    from forcegrasp.model.contact import contact_likelihood, nearest_part

    pts = torch.as_tensor(obj.points, dtype=torch.float64)
    nrm = torch.as_tensor(obj.normals, dtype=torch.float64)
    v = vertices.detach().double()
    c = contact_likelihood(pts, v, nrm).numpy().astype(np.float64)
    p = nearest_part(pts, v, parts).numpy().astype(np.int64)
    return c, p


def maps_from_hand(
    obj: GraspObject,
    hand: HandOutput,
    b: int = 0,
    gravity: tuple[float, float, float] | np.ndarray = (0.0, 0.0, -1.0),
    config: SynthConfig | None = None,
) -> Any:
    """Contact, part and force maps of grasp ``b`` of ``hand`` on ``obj`` without a simulator.

    Contact and part follow ``forcegrasp.model.contact``; the force map spreads the force-closure QP's
    part forces (unknown normal forces solved for, :mod:`.force_closure`) evenly over each part's
    contact points (contact > 0.11 and nearest part = that part), as the labelling spreads its
    contacts. Returns a ``forcegrasp.model.contact.ContactMaps``.
    """
    from forcegrasp.model.contact import ContactMaps

    g = np.asarray(gravity, dtype=np.float64)
    g = g / np.linalg.norm(g)
    sub = hand.take([b])
    rec = assess_hands(obj, sub, g, config or SynthConfig())[0]
    return ContactMaps(contact=rec["contact"], part=rec["part"], force=rec["force"])


def assess_hands(
    obj: GraspObject, out: HandOutput, g_unit: np.ndarray, cfg: SynthConfig, maps: bool = True
) -> list[dict[str, Any]]:
    """Per grasp of ``out``: force-closure energies, QP part forces, penetration, and (when
    ``maps``) the maps; :func:`add_maps` adds them later to the records that need them."""
    obj_pts = torch.as_tensor(obj.points, dtype=torch.float32)
    obj_nrm = torch.as_tensor(obj.normals, dtype=torch.float32)
    g = g_unit * cfg.gravity_mps2
    inertia = object_inertia(obj, cfg)
    with torch.no_grad():
        verts = out.vertices.float()
        per_part, _ = L.part_distances(obj_pts, verts, out.parts)
        cp, cn, _, dmin = soft_part_contacts(per_part, obj_pts, obj_nrm)
        sdf_v = obj.sdf(verts)
        nrm_v = sdf_normals(obj, verts)  # shared by the three read-outs
        g_t = torch.as_tensor(g_unit, dtype=torch.float32)
        balance = squeeze_balance(obj, verts, sdf_v, g_t, normals=nrm_v)
        encl = enclosure(obj, verts, sdf_v, normals=nrm_v)
        encl_g = enclosure(obj, verts, sdf_v, g_t, normals=nrm_v)
    dir_qp = (  # from the same contacts, not computed again
        contact_direction_energies(cp, cn, dmin, inertia, cfg).mean(axis=1)
        if cfg.rank_directions > 0
        else np.zeros(out.batch_size)
    )
    recs: list[dict[str, Any]] = []
    for b in range(out.batch_size):
        d = dmin[b].numpy().astype(np.float64)
        act = d < cfg.contact_dist_m
        s = np.ones(NUM_PARTS)
        p = cp[b].double().numpy()
        n = cn[b].double().numpy()
        sol, idx = solve_contacts(p, n, s, act, g, cfg, inertia)
        act_np = act.copy()
        act_np[0] = False
        sol_np, _ = solve_contacts(p, n, s, act_np, g, cfg, inertia)
        part_force = np.zeros(NUM_PARTS)
        part_force[idx] = sol.forces_n
        # The evaluation measures depth exactly; the grid under-reads it at thin parts (a clamp's
        # jaw read 4.4 mm on the grid and 5.1 mm exactly), so rank on the exact value.
        depth_mm = max(0.0, -float(exact_sdf(obj, verts[b].double().numpy()).min())) * 1000.0
        total_f = part_force.sum()
        palm_share = float(part_force[0] / total_f) if total_f > 0 else 0.0
        n_parts = int(act.sum())
        opposed = pads_oppose(
            d,
            n,
            cfg.contact_dist_m
            if cfg.rank_opposition_touch_m is None
            else cfg.rank_opposition_touch_m,
            cfg.rank_opposition_max_cos,
        )
        tray = is_tray(out.vertices[b], out.joints[b], out.parts, g_unit)
        score = (
            sol.energy
            + 0.5 * sol_np.energy
            + 10.0 * max(0.0, depth_mm - 1000.0 * cfg.squeeze_cap_m)
            + (100.0 if depth_mm >= 5.0 else 0.0)
            + (100.0 if n_parts < 2 else 0.0)
            + (0.0 if opposed else cfg.rank_opposition_penalty)
            + (cfg.rank_tray_penalty if tray else 0.0)
            + cfg.rank_enclosure * max(0.0, cfg.enclosure_margin - float(encl[b]))
            + cfg.rank_gravity_enclosure * max(0.0, cfg.enclosure_margin - float(encl_g[b]))
            + cfg.rank_directions * float(dir_qp[b])
        )
        recs.append(
            {
                "energies": {
                    "fc_energy": float(sol.energy),
                    "fc_energy_no_palm": float(sol_np.energy),
                    "max_depth_mm": depth_mm,
                    "n_contact_parts": float(n_parts),
                    "palm_force_share": palm_share,
                    "qp_force_n": float(total_f),
                    "pad_opposition": float(opposed),
                    "tray": float(tray),
                    "balance": float(balance[b]),
                    "enclosure": float(encl[b]),
                    "gravity_enclosure": float(encl_g[b]),
                    "score": float(score),
                },
                "part_force": part_force,
                "part_points": p,
                "part_normals": n,
                "qp_parts": idx[sol.forces_n > 1e-6] if len(idx) else idx,
            }
        )
        if cfg.rank_directions > 0:  # the mean over the ranking directions, (m/s^2)^2
            recs[-1]["energies"]["direction_qp_energy"] = float(dir_qp[b])
        if maps:
            add_maps(obj, out.vertices[b], out.parts, recs[-1])
    return recs


def add_maps(
    obj: GraspObject, vertices: torch.Tensor, parts: torch.Tensor, rec: dict[str, Any]
) -> None:
    """Add ``contact``, ``part`` and ``force`` (N,) maps of one hand (V, 3) to its record: the QP's
    part forces spread evenly over each part's contact points (contact > 0.11, nearest part)."""
    contact, part = _maps(obj, vertices, parts)
    force = np.zeros(contact.shape[0], dtype=np.float64)
    for h in rec["qp_parts"]:
        aff = (part == h) & (contact > 0.11)
        if aff.any():
            force[aff] = rec["part_force"][h] / aff.sum()
    rec.update(contact=contact, part=part, force=force)
