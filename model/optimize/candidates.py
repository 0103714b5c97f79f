"""Candidate starts of the physics-only synthesizer: approach, grasp type, spin, placement.

Each candidate:

1. an approach direction (from the hand to the object) from every side: from below (the palm under
   the object, within ~32 deg of up), from the side (within 30 deg of horizontal) or from above
   (the palm over the object), in the shares of ``SynthConfig.approach_shares``;
2. the object's local size there: the object points within ``local_radius_m`` of where the approach
   line meets the surface, projected onto the plane across the approach; their principal axes give
   a thin direction and a width across it (5-95 percentile extent) and a long one;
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
from forcegrasp.model.optimize.preshapes import PRESHAPES, hand_frame, preshape_pose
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
            a = joints[k][list(PRESHAPES[k].centre)[1:]].mean(0) - joints[k][16]
            a = a - (a @ n_h) * n_h
        close_axis[k] = a / np.linalg.norm(a)
    shares = dict(cfg.approach_shares)
    kinds = list(shares)
    probs = np.asarray([shares[k] for k in kinds], dtype=np.float64)
    probs = probs / probs.sum()
    cands = []
    for _ in range(m):
        kind = kinds[int(rng.choice(len(kinds), p=probs))]
        d = approach_direction(up, kind, rng)
        e1, e2 = _perp_basis(d)
        jit = 0.15 * radius * rng.uniform(-1, 1, size=2)
        lateral = jit[0] * e1 + jit[1] * e2
        surf = _surface_point(pts, d, lateral)
        thin, width, _, length = local_size(pts, d, surf, cfg.local_radius_m)
        allowed = grasp_types_for_width(width, length) if cfg.size_rule else tuple(types)
        gt = allowed[int(rng.integers(len(allowed)))]
        ps = PRESHAPES[gt]
        # Spin: the closing axis across the thin direction, either sign, jittered.
        a_h = close_axis[gt]
        psi0 = np.arctan2(thin @ e2, thin @ e1)
        psi = psi0 + (np.pi if rng.uniform() < 0.5 else 0.0) + rng.normal(0.0, cfg.spin_jitter_rad)
        a_w = np.cos(psi) * e1 + np.sin(psi) * e2
        # Rotation taking n_h -> d and a_h -> a_w (a_h is perpendicular to n_h).
        b_h = np.cross(n_h, a_h)
        b_w = np.cross(d, a_w)
        rot = np.stack([d, a_w, b_w], axis=1) @ np.stack([n_h, a_h, b_h], axis=1).T
        if not cfg.size_rule:  # the old random spin about the approach
            u, v = _perp_basis(d)
            psi = rng.uniform(0.0, 2.0 * np.pi)
            f_w = np.cos(psi) * u + np.sin(psi) * v
            rot = np.stack([d, f_w, np.cross(f_w, d)], axis=1) @ hand_basis.T
        j = joints[gt]
        if ps.centre == "palm":
            c_h = fr.palm_centre.numpy()
            offset = cfg.start_offset_m
        else:
            c_h = j[list(ps.centre)].mean(0)
            offset = 0.0
        target = surf - offset * d
        # Place c_h at target: R c_h + t = target.
        rt = torch.from_numpy(rot)[None]
        tt = torch.from_numpy(target - rot @ c_h)[None]
        root = torch.from_numpy(j[0])
        go, tr = rigid_to_hand_params(rt, tt, root[None])
        cands.append(
            Candidate(gt, go[0].float(), tr[0].float(), poses[gt].clone(), priors[gt].clone())
        )
    return cands
