"""Candidate starts of the physics-only synthesizer: approach, grasp type, spin, placement.

Each candidate:

1. an approach direction (from the hand to the object) from every side: from below (the palm under
   the object, within ~32 deg of up), from the side (within 30 deg of horizontal) or from above
   (the palm over the object), in the shares of ``SynthConfig.approach_shares``;
2. the object's local size there: the object points within ``local_radius_m`` of where the approach
   line meets the surface, projected onto the plane across the approach; their principal axes give
   a thin direction and a width across it (5-95 percentile extent) and a long one;
   with ``SynthConfig.span_rule`` the whole cross-section is measured instead
   (:func:`cross_span`): of several approaches drawn in the band, one is taken where the object
   is narrow enough to close across, near the centre of mass, and a share of those can become a
   pinch opened to the whole width (``span_pinch_share``);
3. a grasp type that fits that size (:func:`grasp_types_for_width`): a pinch or tripod on small
   parts, a power wrap around thin long parts, wraps on medium widths, a spherical grasp on wide
   ones (a lateral pinch on thin flat ones);
4. a spin about the approach that puts the hand's closing direction across the thin direction:
   for a wrap the finger direction (the fingers curl across the thin width, the long axis lies
   along the knuckles), for a pinch the thumb-to-fingers axis of the pre-shape;
5. a placement: the palm (or the fingertips of a pinch) just off the surface on the approach line
   through (near) the centre of mass.

Seeded, deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from forcegrasp.model.objects.types import GraspObject
from forcegrasp.model.optimize.config import SynthConfig
from forcegrasp.model.optimize.optimizer import pose_argument
from forcegrasp.model.optimize.preshapes import PRESHAPES, PreShape, hand_frame, preshape_pose
from forcegrasp.model.optimize.registration import rigid_to_hand_params


@dataclass
class Candidate:
    """One start: grasp type, global pose (axis-angle, metres), start and pre-shape finger poses (45,)."""

    grasp_type: str
    global_orient: torch.Tensor  # (3,)
    transl: torch.Tensor  # (3,)
    pose: torch.Tensor  # (45,) start
    prior: torch.Tensor  # (45,) the full pre-shape


def _perp_basis(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(d, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(d, u)


APPROACH_COS: dict[str, tuple[float, float]] = {
    "below": (0.85, 1.0),
    "side_below": (0.15, 0.85),
    "side": (-0.5, 0.5),
    "above": (-1.0, -0.5),
}


def approach_direction(up: np.ndarray, kind: str | bool, rng: np.random.Generator) -> np.ndarray:
    """(3,) unit direction from the hand to the object, its cosine with ``up`` uniform in the band of
    ``kind``: ``"below"`` (palm under the object, within ~32 deg of up), ``"side_below"`` (the
    first synthesizer's second band, cosine 0.15-0.85), ``"side"`` (within 30 deg of horizontal)
    or ``"above"`` (palm over the object). ``True`` / ``False`` mean ``below`` / ``side_below``."""
    if kind is True:
        kind = "below"
    lo, hi = (0.15, 0.85) if kind is False else APPROACH_COS[str(kind)]
    c = rng.uniform(lo, hi)
    phi = rng.uniform(0.0, 2.0 * np.pi)
    e1, e2 = _perp_basis(up)
    s = np.sqrt(max(0.0, 1.0 - c * c))
    d = c * up + s * (np.cos(phi) * e1 + np.sin(phi) * e2)
    return d / np.linalg.norm(d)


def _surface_point(points: np.ndarray, d: np.ndarray, lateral: np.ndarray) -> np.ndarray:
    """The first object point met by a ray along ``d`` through ``lateral`` (a point near the CoM)."""
    rel = points - lateral
    along = rel @ d
    perp = np.linalg.norm(rel - along[:, None] * d, axis=1)
    near = perp < 0.012
    if not near.any():
        near = perp <= np.partition(perp, min(8, len(perp) - 1))[min(8, len(perp) - 1)]
    idx = np.flatnonzero(near)
    return points[idx[np.argmin(along[idx])]]


def local_size(
    points: np.ndarray, d: np.ndarray, contact: np.ndarray, radius_m: float
) -> tuple[np.ndarray, float, np.ndarray, float]:
    """The object's size across the approach ``d`` near ``contact``.

    Returns:
        thin (3,) unit direction across ``d``, width along it (m, 5-95 percentile extent), long
        (3,) unit direction across ``d`` and ``thin``, length along it (m).
    """
    near = points[np.linalg.norm(points - contact, axis=1) < radius_m]
    if len(near) < 8:
        near = points
    q = near - near.mean(0)
    q = q - np.outer(q @ d, d)
    e1, e2 = _perp_basis(d)
    xy = np.stack([q @ e1, q @ e2], axis=1)
    w, v = np.linalg.eigh(xy.T @ xy)
    axes = [v[0, k] * e1 + v[1, k] * e2 for k in range(2)]  # ascending variance
    ext = [float(np.subtract(*np.percentile(q @ a, [95, 5]))) for a in axes]
    return axes[0], ext[0], axes[1], ext[1]


def cross_span(
    points: np.ndarray, d: np.ndarray, contact: np.ndarray, slab_m: float, n_spins: int = 18
) -> tuple[np.ndarray, float, np.ndarray, float, float]:
    """The object's narrowest whole cross-section across the approach ``d`` at ``contact``.

    For each of ``n_spins`` closing directions ``c`` across ``d`` (half a turn), the knuckle axis
    is ``b = d x c``; the hand covers the object points within ``slab_m`` of ``contact`` along
    ``b``, and they span the object's whole width along ``c`` (2-98 percentile extent), however
    far from the contact they lie (unlike :func:`local_size`, which sees a patch). The narrowest
    ``c`` is the one the fingers can close across.

    Args:
        points: (N, 3) object points, metres. d: (3,) unit approach. contact: (3,) point.
        slab_m: half-thickness of the slab along the knuckle axis, metres.

    Returns:
        c (3,) unit closing direction, width along it (m), b (3,) unit knuckle axis, the
        object's whole extent along ``b`` (m), and where the middle of the width lies along
        ``c`` from ``contact`` (m).
    """
    e1, e2 = _perp_basis(d)
    psi = np.arange(n_spins) * (np.pi / n_spins)
    cs = np.cos(psi)[:, None] * e1 + np.sin(psi)[:, None] * e2  # (S, 3)
    bs = np.cross(d[None], cs)
    rel = points - contact
    along_b = rel @ bs.T  # (N, S)
    along_c = rel @ cs.T
    sel = np.abs(along_b) < slab_m
    count = sel.sum(0)
    ranked = np.sort(np.where(sel, along_c, np.inf), axis=0)  # the slab's points first
    cols = np.arange(n_spins)
    last = np.maximum(count - 1, 0)
    lo = ranked[np.floor(0.02 * last).astype(int), cols]
    hi = ranked[np.floor(0.98 * last).astype(int), cols]
    widths = np.where(count >= 8, hi - lo, np.inf)  # 2-98 percentile extent (nearest rank)
    k = int(np.argmin(widths))
    if not np.isfinite(widths[k]):
        thin, w, long_, ln = local_size(points, d, contact, 2.0 * slab_m)
        return thin, w, long_, ln, 0.0
    length = float(np.subtract(*np.percentile(along_b[:, k], [98, 2])))
    return cs[k], float(widths[k]), bs[k], length, float(0.5 * (lo[k] + hi[k]))


def grasp_types_for_width(width_m: float, length_m: float) -> tuple[str, ...]:
    """Grasp types that fit a part ``width_m`` across and ``length_m`` long (hand sizes of the
    default hand: a pinch spans up to ~4 cm, a wrap closes around 2-8 cm, a spherical grasp
    spans up to ~11 cm). A type listed twice is drawn twice as often: measured on training
    objects (pudding box, cups, a procedural shape; 36 candidates, MuJoCo 1 s hold of 1 kg),
    wraps held in 50-58 % of the candidates, pinches and tripods in 0 %, so pinches are kept to
    parts too small for a wrap."""
    w, ln = width_m * 100.0, length_m * 100.0
    if w < 2.5:
        small = ("precision_pinch", "tripod", "lateral_pinch")
        return small + (("power_wrap", "power_wrap") if ln > 8.0 else ())
    if w < 4.5:
        return ("tripod", "power_wrap", "power_wrap", "medium_wrap")
    if w < 8.0:
        return ("power_wrap", "medium_wrap", "spherical")
    return ("medium_wrap", "spherical")


def _span_approach(
    pts: np.ndarray,
    up: np.ndarray,
    kind: str,
    radius: float,
    cfg: SynthConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """An approach in band ``kind`` where the object is narrow enough to close across.

    ``cfg.span_tries`` approaches of the band are drawn; each gets its narrowest whole
    cross-section (:func:`cross_span`). Of those no wider than ``cfg.wrap_max_width_m``, one
    whose surface point is within ``cfg.span_com_slack_m`` of the nearest to the centre of mass
    is taken at random; with none, the narrowest.

    Returns:
        d (3,), the surface point moved to the middle of the width (3,), the closing direction
        (3,), its width and the extent along the knuckles (m).
    """
    tries = []
    for _ in range(max(1, cfg.span_tries)):
        d = approach_direction(up, kind, rng)
        e1, e2 = _perp_basis(d)
        jit = 0.15 * radius * rng.uniform(-1, 1, size=2)
        surf = _surface_point(pts, d, jit[0] * e1 + jit[1] * e2)
        c, width, _, length, mid = cross_span(pts, d, surf, cfg.span_slab_m)
        tries.append((d, surf + mid * c, c, width, length))
    fit = [t for t in tries if t[3] <= cfg.wrap_max_width_m]
    if not fit:
        return min(tries, key=lambda t: t[3])
    # Near the centre of mass (the origin): an end of a long part is narrow too, but held
    # there the object's weight twists out of the grip.
    reach = np.asarray([float(np.linalg.norm(t[1])) for t in fit])
    near = np.flatnonzero(reach <= reach.min() + cfg.span_com_slack_m)
    return fit[int(near[rng.integers(len(near))])]


def _pinch_axis(joints: np.ndarray, ps: PreShape) -> np.ndarray:
    """(3,) from the thumb tip (the first centre tip) to the mean of the other centre tips of the
    tip-centred pre-shape ``ps``, in ``joints`` (21, 3) (not normalised)."""
    if isinstance(ps.centre, str):
        raise ValueError(f"{ps.name} is centred on the palm: it has no pinch axis")
    tips = list(ps.centre)
    return joints[tips[1:]].mean(0) - joints[tips[0]]


def _opened_to(layer: Any, grasp_type: str, aperture_m: float) -> tuple[torch.Tensor, np.ndarray]:
    """The start pose (45,) of a tip-centred pre-shape opened so that its thumb tip and the mean
    of its other centre tips are about ``aperture_m`` apart (flexion scale searched on a grid
    from straight to the pre-shape's open scale), and its joints (21, 3)."""
    ps = PRESHAPES[grasp_type]
    best: tuple[float, torch.Tensor, np.ndarray] | None = None
    for scale in np.linspace(0.0, ps.open_scale, 11):
        pose = preshape_pose(layer, grasp_type, scale=float(scale))
        with torch.no_grad():
            j = layer(hand_pose=pose_argument(layer, pose[None])).joints[0].double().numpy()
        gap = abs(float(np.linalg.norm(_pinch_axis(j, ps))) - aperture_m)
        if best is None or gap < best[0]:
            best = (gap, pose, j)
    assert best is not None
    return best[1], best[2]


def make_candidates(
    obj: GraspObject, layer: Any, m: int, up: np.ndarray, cfg: SynthConfig, rng: np.random.Generator
) -> list[Candidate]:
    """``m`` seeded starts (see the module docstring)."""
    fr = hand_frame(layer)
    n_h = fr.palm_normal.numpy()
    f_h = fr.finger_dir.numpy()
    s_h = np.cross(f_h, n_h)
    hand_basis = np.stack([n_h, f_h, s_h], axis=1)  # columns
    types = list(PRESHAPES)
    pts = np.asarray(obj.points, dtype=np.float64)
    radius = float(np.linalg.norm(pts, axis=1).max())
    poses = {k: preshape_pose(layer, k, scale=PRESHAPES[k].open_scale) for k in types}
    priors = {k: preshape_pose(layer, k, scale=1.0) for k in types}
    with torch.no_grad():
        joints = {
            k: layer(hand_pose=pose_argument(layer, poses[k][None])).joints[0].double().numpy()
            for k in types
        }
    # The hand-frame direction that must lie across the object's thin width (module docstring).
    close_axis: dict[str, np.ndarray] = {}
    for k in types:
        if PRESHAPES[k].centre == "palm":
            a = f_h.copy()
        else:
            a = _pinch_axis(joints[k], PRESHAPES[k])
            a = a - (a @ n_h) * n_h
        close_axis[k] = a / np.linalg.norm(a)
    shares = dict(cfg.approach_shares)
    kinds = list(shares)
    probs = np.asarray([shares[k] for k in kinds], dtype=np.float64)
    probs = probs / probs.sum()
    cands = []
    for _ in range(m):
        kind = kinds[int(rng.choice(len(kinds), p=probs))]
        if cfg.span_rule:
            d, surf, thin, width, length = _span_approach(pts, up, kind, radius, cfg, rng)
        else:
            d = approach_direction(up, kind, rng)
            e1, e2 = _perp_basis(d)
            jit = 0.15 * radius * rng.uniform(-1, 1, size=2)
            lateral = jit[0] * e1 + jit[1] * e2
            surf = _surface_point(pts, d, lateral)
            thin, width, _, length = local_size(pts, d, surf, cfg.local_radius_m)
        e1, e2 = _perp_basis(d)
        allowed = grasp_types_for_width(width, length) if cfg.size_rule else tuple(types)
        gt = allowed[int(rng.integers(len(allowed)))]
        start, j, inset = poses[gt], joints[gt], 0.0
        if (
            cfg.span_rule
            and width <= cfg.span_pinch_max_width_m
            and rng.uniform() < cfg.span_pinch_share
        ):
            # Across the whole width: the pads open to the width plus a clearance, their centre
            # sunk past the surface so that they straddle the object.
            gt = cfg.span_pinch_type
            start, j = _opened_to(layer, gt, width + cfg.span_pinch_clearance_m)
            depth = float(np.ptp(pts @ d))
            inset = min(cfg.span_pinch_inset_m, 0.4 * depth)
        ps = PRESHAPES[gt]
        # Spin: the closing axis across the thin direction, either sign, jittered.
        a_h, p_h = close_axis[gt], n_h
        if inset > 0.0:
            # The opened pinch: its own thumb-to-fingers axis, all of it across the width (not
            # only its part across the palm normal), and the palm normal made square to it.
            a = _pinch_axis(j, ps)
            a_h = a / np.linalg.norm(a)
            p_h = n_h - (n_h @ a_h) * a_h
            p_h = p_h / np.linalg.norm(p_h)
        psi0 = np.arctan2(thin @ e2, thin @ e1)
        spin_sd = cfg.spin_jitter_rad if inset == 0.0 else 0.25 * cfg.spin_jitter_rad
        psi = psi0 + (np.pi if rng.uniform() < 0.5 else 0.0) + rng.normal(0.0, spin_sd)
        a_w = np.cos(psi) * e1 + np.sin(psi) * e2
        # Rotation taking p_h -> d and a_h -> a_w (a_h is perpendicular to p_h).
        b_h = np.cross(p_h, a_h)
        b_w = np.cross(d, a_w)
        rot = np.stack([d, a_w, b_w], axis=1) @ np.stack([p_h, a_h, b_h], axis=1).T
        if not cfg.size_rule:  # the old random spin about the approach
            u, v = _perp_basis(d)
            psi = rng.uniform(0.0, 2.0 * np.pi)
            f_w = np.cos(psi) * u + np.sin(psi) * v
            rot = np.stack([d, f_w, np.cross(f_w, d)], axis=1) @ hand_basis.T
        if ps.centre == "palm":
            c_h = fr.palm_centre.numpy()
            offset = cfg.start_offset_m
        else:
            tips = list(ps.centre)
            if inset > 0.0:  # the middle of the pinch axis: thumb and fingers straddle it
                c_h = 0.5 * (j[tips[0]] + j[tips[1:]].mean(0))
            else:
                c_h = j[tips].mean(0)
            offset = -inset
        target = surf - offset * d
        # Place c_h at target: R c_h + t = target.
        rt = torch.from_numpy(rot)[None]
        tt = torch.from_numpy(target - rot @ c_h)[None]
        root = torch.from_numpy(j[0])
        go, tr = rigid_to_hand_params(rt, tt, root[None])
        cands.append(Candidate(gt, go[0].float(), tr[0].float(), start.clone(), priors[gt].clone()))
    return cands
