"""Loss terms of the pose optimiser, pure functions over batched tensors.

Distances are metres on input. Each function returns one value per grasp, shape (B,).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from forcegrasp.model.hand.constants import (
    FINGER_JOINTS,
    FINGER_TIP_KEYPOINT,
    FINGERS,
    NUM_PARTS,
    PARENTS,
)

# Children of each of the 16 joints; the distal joints' child is their fingertip keypoint (16..20).
_CHILD: dict[int, int] = {}
for _f, (_a, _b, _c) in FINGER_JOINTS.items():
    _CHILD[_a] = _b
    _CHILD[_b] = _c
    _CHILD[_c] = FINGER_TIP_KEYPOINT[_f]
_PALM_JOINTS = (0,) + tuple(j[0] for j in FINGER_JOINTS.values())


def part_centres_from_joints(joints: torch.Tensor) -> torch.Tensor:
    """The paper's hand part centres, "the average position of connected joints".

    Args:
        joints: (B, 21, 3) the 16 MANO joints and 5 tips, metres.

    Returns:
        (B, 16, 3): part 0 (palm) is the mean of the wrist and the five proximal finger joints; part j
        (a phalanx) is the mean of joint j and its child (the tip for a distal phalanx).
    """
    palm = joints[:, list(_PALM_JOINTS)].mean(dim=1, keepdim=True)
    idx = torch.tensor([_CHILD[j] for j in range(1, NUM_PARTS)], device=joints.device)
    phal = 0.5 * (joints[:, 1:NUM_PARTS] + joints[:, idx])
    return torch.cat([palm, phal], dim=1)


def keypoint_loss(
    centres: torch.Tensor, kp_parts: torch.Tensor, targets: torch.Tensor, mask: torch.Tensor
) -> torch.Tensor:
    """L_kp = sum_h |p_h^hand - q_h|^2 over the chosen keypoint parts.

    Args:
        centres: (B, 16, 3) posed part centres, metres.
        kp_parts: (B, K) long part ids; targets: (B, K, 3) metres; mask: (B, K) 1 for used keypoints.

    Returns:
        (B,) in m^2.
    """
    sel = torch.gather(centres, 1, kp_parts[..., None].expand(-1, -1, 3))
    return (((sel - targets) ** 2).sum(-1) * mask).sum(-1)


def vertex_normals(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Area-weighted unit vertex normals of a batched mesh.

    Args:
        vertices: (B, V, 3); faces: (F, 3) long.

    Returns:
        (B, V, 3) unit normals (outward for a consistently wound surface).
    """
    v0 = vertices[:, faces[:, 0]]
    v1 = vertices[:, faces[:, 1]]
    v2 = vertices[:, faces[:, 2]]
    fn = torch.linalg.cross(v1 - v0, v2 - v0)  # (B, F, 3), length = 2 * area
    out = torch.zeros_like(vertices)
    for k in range(3):
        out = out.index_add(1, faces[:, k], fn)
    return out / out.norm(dim=-1, keepdim=True).clamp(min=1e-12)


def nearest_part_vertices(
    obj_points: torch.Tensor, vertices: torch.Tensor, parts: torch.Tensor
) -> torch.Tensor:
    """Index of the nearest hand vertex of each part for every object point (no gradient).

    One k-d tree per (grasp, part) over the hand vertices (scipy), queried with all object points.

    Args:
        obj_points: (N, 3); vertices: (B, V, 3); parts: (V,) long in [0, 16).

    Returns:
        (B, N, 16) long vertex indices (a part with no vertex gets vertex 0).
    """
    from scipy.spatial import cKDTree

    p = obj_points.detach().double().cpu().numpy()
    v = vertices.detach().double().cpu().numpy()
    pr = parts.cpu().numpy()
    groups = [np.flatnonzero(pr == h) for h in range(NUM_PARTS)]
    out = np.zeros((v.shape[0], p.shape[0], NUM_PARTS), dtype=np.int64)
    for b in range(v.shape[0]):
        for h, g in enumerate(groups):
            if g.size == 0:
                continue
            _, i = cKDTree(v[b, g]).query(p, k=1)
            out[b, :, h] = g[i]
    return torch.from_numpy(out).to(vertices.device)


def part_distances(
    obj_points: torch.Tensor,
    vertices: torch.Tensor,
    parts: torch.Tensor,
    idx: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Distance of each object point to the nearest hand vertex of each part.

    The nearest vertices come from :func:`nearest_part_vertices` (or ``idx``, a cached result of it:
    the optimisers refresh it every few steps, as the hand moves little between steps); the
    distance to them is computed differentiably.

    Args:
        obj_points: (N, 3) metres; vertices: (B, V, 3) metres; parts: (V,) long in [0, 16).
        idx: (B, N, 16) nearest vertex per part, or None to compute it.

    Returns:
        per_part: (B, N, 16) metres (differentiable in ``vertices``).
        nearest: (B, N) long, index of the nearest hand vertex over all parts.
    """
    bsz = vertices.shape[0]
    p = obj_points.to(vertices.dtype)
    if idx is None:
        idx = nearest_part_vertices(p, vertices, parts)
    sel = torch.gather(vertices, 1, idx.reshape(bsz, -1, 1).expand(-1, -1, 3)).reshape(
        bsz, p.shape[0], NUM_PARTS, 3
    )
    per_part = torch.sqrt(((sel - p[None, :, None]) ** 2).sum(-1) + 1e-12)
    counts = torch.bincount(parts, minlength=NUM_PARTS)
    per_part = torch.where(
        (counts == 0).to(per_part.device), torch.full_like(per_part, 1e3), per_part
    )
    best = per_part.detach().argmin(dim=-1, keepdim=True)
    nearest = torch.gather(idx, 2, best).squeeze(-1)
    return per_part, nearest


def target_vertex_index(
    obj_points: torch.Tensor,
    vertices: torch.Tensor,
    parts: torch.Tensor,
    target_part: torch.Tensor,
    use_part: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per object point the hand vertex its contact distance is measured to (no gradient).

    Points with ``use_part`` take the nearest vertex of their target part (the paper's partitioned
    distance), the others the nearest vertex of the whole hand. One k-d tree per grasp over all
    vertices and one per (grasp, target part) over that part's vertices (scipy).

    Args:
        obj_points: (N, 3); vertices: (B, V, 3); parts: (V,) long; target_part: (B, N) long;
        use_part: (B, N) bool.

    Returns:
        idx: (B, N) vertex index for the contact distance; nearest: (B, N) nearest vertex overall.
    """
    from scipy.spatial import cKDTree

    p = obj_points.detach().double().cpu().numpy()
    v = vertices.detach().double().cpu().numpy()
    pr = parts.cpu().numpy()
    tp = target_part.cpu().numpy()
    up = use_part.cpu().numpy()
    idx = np.zeros((v.shape[0], p.shape[0]), dtype=np.int64)
    nearest = np.zeros_like(idx)
    for b in range(v.shape[0]):
        _, nearest[b] = cKDTree(v[b]).query(p, k=1)
        idx[b] = nearest[b]
        for h in np.unique(tp[b][up[b]]):
            g = np.flatnonzero(pr == h)
            sel = np.flatnonzero(up[b] & (tp[b] == h))
            if g.size == 0 or sel.size == 0:
                continue
            _, i = cKDTree(v[b, g]).query(p[sel], k=1)
            idx[b, sel] = g[i]
    dev = vertices.device
    return torch.from_numpy(idx).to(dev), torch.from_numpy(nearest).to(dev)


def distances_to(
    obj_points: torch.Tensor, vertices: torch.Tensor, idx: torch.Tensor
) -> torch.Tensor:
    """(B, N) distance from each object point to hand vertex ``idx[b, i]``, metres, differentiable."""
    sel = torch.gather(vertices, 1, idx[..., None].expand(-1, -1, 3))
    return torch.sqrt(((sel - obj_points.to(vertices.dtype)[None]) ** 2).sum(-1) + 1e-12)


def contact_loss_at(
    dist_m: torch.Tensor, target_contact: torch.Tensor, contact_fn=None
) -> torch.Tensor:
    """L_c from per-point distances already partitioned by part (see :func:`target_vertex_index`).

    Args:
        dist_m: (B, N) metres; target_contact: (B, N) in [0, 1].

    Returns:
        (B,) sum over points of |C_hat - C|.
    """
    fn = contact_fn or contact_from_distance
    return (fn(dist_m) - target_contact).abs().sum(-1)


def contact_from_distance(dist_m: torch.Tensor, scale_m: float = 0.001) -> torch.Tensor:
    """Contact likelihood C = min(1 / d, 1) of the paper with d in units of ``scale_m`` (1 mm).

    C is 1 within 1 mm, 0.2 at 5 mm, 0.1 at 1 cm; differentiable (subgradient 0 inside 1 mm).
    """
    return torch.clamp(scale_m / dist_m.clamp(min=1e-9), max=1.0)


def sdf_penetration(sdf_at_vertices: torch.Tensor, margin_m: float = 0.0) -> torch.Tensor:
    """Penetration of hand vertices into the object: sum of relu(-sdf - margin), (B, V) -> (B,) metres."""
    return torch.relu(-sdf_at_vertices - margin_m).sum(-1)


def sdf_for_penetration(obj: Any, vertices: torch.Tensor, margin_m: float = 0.0) -> torch.Tensor:
    """The object's SDF at hand vertices (B, V, 3) -> (B, V) metres, for :func:`sdf_penetration`.

    The values are ``obj.sdf(vertices)``; the gradient flows only through the vertices deeper than
    ``margin_m``, the only ones whose penetration term has a gradient. The grid is queried without
    gradient at every vertex and again, with it, at those few, which saves most of the SDF's
    backward pass. Use :meth:`obj.sdf` where the SDF's gradient outside the object is read.
    """
    if not vertices.requires_grad:
        return obj.sdf(vertices)
    with torch.no_grad():
        sdf = obj.sdf(vertices)
    deep = sdf < -margin_m
    if bool(deep.any()):
        sdf = sdf.index_put((deep,), obj.sdf(vertices[deep]))
    return sdf


def inside_hand_penetration(
    obj_points: torch.Tensor,
    vertices: torch.Tensor,
    normals: torch.Tensor,
    nearest: torch.Tensor,
    max_depth_m: float = 0.01,
    allow_v: torch.Tensor | None = None,
) -> torch.Tensor:
    """Object points inside the hand: the signed distance to the nearest hand vertex along its normal.

    An object point ``p`` with nearest hand vertex ``v`` (outward normal ``n``) is inside the hand when
    ``(p - v) . n < 0``; its depth is ``-(p - v) . n``, counted only within ``max_depth_m`` (a point
    farther than a finger's half-thickness from its nearest vertex is outside whatever the sign says).
    This covers what the SDF at hand vertices misses: a thin object edge or a corner pushed into a
    finger pad between vertices.

    Args:
        obj_points: (N, 3); vertices, normals: (B, V, 3); nearest: (B, N) long.
        allow_v: optional (B, V) metres: a point counts only by how much its depth exceeds its
            nearest vertex's allowance (the squeeze's, ``grip``); None: no allowance.

    Returns:
        (B,) sum of depths, metres.
    """
    bsz = vertices.shape[0]
    idx = nearest[..., None].expand(-1, -1, 3)
    v = torch.gather(vertices, 1, idx)
    n = torch.gather(normals, 1, idx)
    p = obj_points.to(vertices.dtype).expand(bsz, -1, -1)
    diff = p - v
    signed = (diff * n).sum(-1)
    close = diff.norm(dim=-1) < max_depth_m
    if allow_v is not None:
        signed = signed + torch.gather(allow_v, 1, nearest)
    depth = torch.relu(-signed) * close
    return depth.sum(-1)


# Finger segments for the self-penetration capsules: (from keypoint, to keypoint) along each finger.
_SEGMENTS: list[tuple[int, int, str]] = []
for _f, (_a, _b, _c) in FINGER_JOINTS.items():
    _SEGMENTS += [(_a, _b, _f), (_b, _c, _f), (_c, FINGER_TIP_KEYPOINT[_f], _f)]


def self_penetration(joints: torch.Tensor, radius_m: float, samples: int = 4) -> torch.Tensor:
    """Finger-finger collisions: capsules of radius ``radius_m`` on the 15 phalanges.

    Each phalanx is sampled at ``samples`` points; pairs of points on different fingers closer than
    ``2 r`` are penalised by ``relu(2 r - d)^2``. Neighbouring proximal phalanges of adjacent fingers sit
    close at rest, so only the two distal phalanges of each finger and the thumb's whole chain count.

    Args:
        joints: (B, 21, 3) metres.

    Returns:
        (B,) m^2.
    """
    t = torch.linspace(0.0, 1.0, samples, dtype=joints.dtype, device=joints.device)
    pts = []
    fingers = []
    for k, (a, b, f) in enumerate(_SEGMENTS):
        if f != "thumb" and k % 3 == 0:
            continue
        seg = joints[:, a, None] + t[None, :, None] * (joints[:, b] - joints[:, a])[:, None]
        pts.append(seg)
        fingers += [f] * samples
    p = torch.cat(pts, dim=1)  # (B, S, 3)
    fid = torch.tensor([FINGERS.index(f) for f in fingers], device=joints.device)
    other = fid[:, None] != fid[None, :]
    d = torch.cdist(p, p)
    pen = torch.relu(2.0 * radius_m - d) ** 2 * other
    return pen.sum((-1, -2)) / 2.0


def joint_limit_violation(
    hand_pose: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor
) -> torch.Tensor:
    """(B, 45) -> (B,) sum of squared excess beyond the anatomical limits (radians^2)."""
    return (torch.relu(lower - hand_pose) ** 2 + torch.relu(hand_pose - upper) ** 2).sum(-1)


def regulariser(hand_pose: torch.Tensor, betas: torch.Tensor) -> torch.Tensor:
    """The paper's L_reg = |theta|^2 + |beta|^2, (B,)."""
    return (hand_pose**2).sum(-1) + (betas**2).sum(-1)


__all__ = [
    "PARENTS",
    "contact_from_distance",
    "contact_loss_at",
    "distances_to",
    "target_vertex_index",
    "inside_hand_penetration",
    "joint_limit_violation",
    "keypoint_loss",
    "part_centres_from_joints",
    "part_distances",
    "regulariser",
    "sdf_penetration",
    "self_penetration",
    "vertex_normals",
]
