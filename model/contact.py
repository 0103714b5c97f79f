"""Force-aware contact representation: the paper's section "Force-Aware Contact Representation".

Per object sample point ``i`` three maps: contact likelihood ``C_i in [0, 1]``, hand part ``P_i`` of the
nearest hand vertex, and normal force ``F_i >= 0`` (newtons). The force binning used to predict ``F`` as a class is
``forcegrasp.model.force_bins``.

Contact likelihood (the paper: ``C = min(1/d, 1)`` with ``d`` ContactOpt's "capsule distance" between
the object point and the nearest hand vertex). ContactOpt (Grady et al. 2021,
``calculate_contact_capsule`` with its defaults, capsules on the object) places on every object point
``x_i`` with outward unit normal ``n_i`` a capsule whose axis runs along the normal from
``x_i + 0.5 mm n_i`` (outside) to ``x_i - 1.5 mm n_i`` (inside), radius ``r = 1 mm``. ``d`` is the
Euclidean distance from the nearest hand vertex (nearest to ``x_i`` in plain Euclidean distance) to
that axis segment, DIVIDED BY ``r``: a unitless number, 1 on the capsule's surface. So ``C = 1`` while
the hand vertex is within 1 mm of the axis and falls off as ``r / dist``: ``C = 0.5`` at 2 mm,
``C = 0.22`` at about 4.5 mm, ``C = 0.11`` at about 9 mm. The same values as ContactOpt up to its
``+1e-4`` guard in the denominator, which is left out here (the clamp at 1 already guards
``d = 0``). Without object normals the axis collapses to the point (documented fallback).

Parts: 16 hand parts, ids 0..15 in MANO joint order (0 = palm); the paper writes them 1..16.

Force spreading (the paper: ``F_i = N_j / |A_j|`` over the affinity set ``A_j``): see ``spread_forces``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
import torch

if TYPE_CHECKING:  # pragma: no cover
    from forcegrasp.model.hand.types import HandMesh, HandOutput
    from forcegrasp.model.objects.types import GraspObject

NUM_PARTS = 16

CAPSULE_TOP_M = 0.0005
"""Capsule axis end outside the object, metres along the outward normal (ContactOpt's caps_top)."""
CAPSULE_BOTTOM_M = -0.0015
"""Capsule axis end inside the object, metres along the outward normal (ContactOpt's caps_bot)."""
CAPSULE_RADIUS_M = 0.001
"""Capsule radius, metres: the unit of the normalised capsule distance (ContactOpt's caps_rad)."""

SPREAD_THRESHOLD = 0.11
"""Contact likelihood above which an object point may receive a label force (protocol: 0.11,
i.e. the hand within about 9 mm of the capsule axis)."""
SPREAD_FACING_COS = 1e-9
"""Cosine of the spread's facing test: a point faces a contact when ``n . (-push)`` exceeds it.
Not 0: a face at right angles to the push (a box's side above a palm under it) must not face it,
and at exactly 0 rounding decided (MuJoCo's frame of a flat palm contact carries a -3.9e-17
component with one build and machine, none with another). 1e-9 is far above the rounding of a
float64 dot of unit vectors and below the cosines that a stored record's float16 push gives a
face at right angles (1.6e-7 on a die), so no committed record's map changed."""


# ----------------------------------------------------------------------------------------------
# Contact likelihood and nearest part
# ----------------------------------------------------------------------------------------------


def _as_batched(x: torch.Tensor | np.ndarray, name: str) -> tuple[torch.Tensor, bool]:
    t = torch.as_tensor(x)
    if not t.is_floating_point():
        t = t.to(torch.float64)
    if t.ndim == 2 and t.shape[-1] == 3:
        return t[None], False
    if t.ndim == 3 and t.shape[-1] == 3:
        return t, True
    raise ValueError(f"{name} must have shape (N, 3) or (B, N, 3), got {tuple(t.shape)}")


@torch.no_grad()
def nearest_vertex(
    query: torch.Tensor, vertices: torch.Tensor, chunk: int | None = None
) -> torch.Tensor:
    """Index of the nearest vertex (Euclidean) for every query point.

    Args:
        query: (B, N, 3) metres. vertices: (B, V, 3) metres (V >= 1).
        chunk: query points per distance block; None: about 2e7 / (B V), so that a block of
            distances stays under ~160 MB whatever the batch.
    Returns:
        (B, N) long indices into ``vertices``.
    """
    if vertices.shape[-2] == 0:
        raise ValueError("the hand has no vertices")
    if chunk is None:
        chunk = max(1, int(2e7 // max(1, query.shape[0] * vertices.shape[-2])))
    out = []
    v = vertices.to(query.dtype)
    for s in range(0, query.shape[1], chunk):
        d = torch.cdist(query[:, s : s + chunk], v)
        out.append(d.argmin(dim=-1))
    if not out:
        return torch.zeros(query.shape[:2], dtype=torch.long)
    return torch.cat(out, dim=1)


def capsule_distance(
    obj_points: torch.Tensor,
    obj_normals: torch.Tensor | None,
    hand_points: torch.Tensor,
    top_m: float = CAPSULE_TOP_M,
    bottom_m: float = CAPSULE_BOTTOM_M,
    radius_m: float = CAPSULE_RADIUS_M,
) -> torch.Tensor:
    """ContactOpt's normalised capsule distance (unitless) from ``hand_points`` to the capsule axes.

    Args:
        obj_points: (..., 3) object points, metres.
        obj_normals: (..., 3) unit outward normals (None: the axis is the point itself).
        hand_points: (..., 3) the hand vertex paired with each object point, metres.
    Returns:
        (...,) distance to the axis segment divided by ``radius_m`` (differentiable).
    """
    if obj_normals is None:
        delta = hand_points - obj_points
    else:
        top = obj_points + top_m * obj_normals
        axis = (bottom_m - top_m) * obj_normals  # top -> bottom
        rel = hand_points - top
        h = ((rel * axis).sum(-1) / (axis * axis).sum(-1).clamp_min(1e-30)).clamp(0.0, 1.0)
        delta = rel - h[..., None] * axis
    # sqrt with a floor keeps the gradient finite when the hand vertex sits on the axis.
    return torch.sqrt((delta * delta).sum(-1).clamp_min(1e-18)) / radius_m


def contact_likelihood(
    obj_points: torch.Tensor | np.ndarray,
    hand_vertices: torch.Tensor | np.ndarray,
    obj_normals: torch.Tensor | np.ndarray | None = None,
) -> torch.Tensor:
    """The paper's contact likelihood ``C = min(1 / d, 1)`` per object point.

    ``d``: ContactOpt's normalised capsule distance (see the module docstring) from the hand vertex
    nearest to the point. Differentiable w.r.t. ``hand_vertices`` and ``obj_points`` (the nearest
    vertex is picked without gradient); ``C`` is flat (zero gradient) where it equals 1.

    Args:
        obj_points: (N, 3) or (B, N, 3) metres.
        hand_vertices: (V, 3) or (B, V, 3) metres.
        obj_normals: (N, 3) or (B, N, 3) unit outward normals; None: point distance / 1 mm.
    Returns:
        (N,) or (B, N) in [0, 1] (batched if either input is batched), dtype of ``obj_points``.
    """
    p, bp = _as_batched(obj_points, "obj_points")
    v, bv = _as_batched(hand_vertices, "hand_vertices")
    v = v.to(p.dtype)
    bsz = max(p.shape[0], v.shape[0])
    p, v = p.expand(bsz, -1, -1), v.expand(bsz, -1, -1)
    n = None
    if obj_normals is not None:
        n, _ = _as_batched(obj_normals, "obj_normals")
        n = n.to(p.dtype).expand(bsz, -1, -1)
        if n.shape != p.shape:
            raise ValueError(f"obj_normals must match obj_points {tuple(p.shape)}")
    idx = nearest_vertex(p, v)
    q = torch.gather(v, 1, idx[..., None].expand(-1, -1, 3))
    d = capsule_distance(p, n, q)
    c = 1.0 / d.clamp_min(1.0)  # = min(1/d, 1) with a clean gradient
    return c if (bp or bv) else c[0]


def nearest_part(
    obj_points: torch.Tensor | np.ndarray,
    hand_vertices: torch.Tensor | np.ndarray,
    hand_parts: torch.Tensor | np.ndarray,
) -> torch.Tensor:
    """Part id (0..15) of the hand vertex nearest to each object point (the paper's ``P``).

    Args:
        obj_points: (N, 3) or (B, N, 3) metres. hand_vertices: (V, 3) or (B, V, 3) metres.
        hand_parts: (V,) integer part id per hand vertex.
    Returns:
        (N,) or (B, N) long.
    """
    p, bp = _as_batched(obj_points, "obj_points")
    v, bv = _as_batched(hand_vertices, "hand_vertices")
    parts = torch.as_tensor(hand_parts).long().reshape(-1)
    if parts.shape[0] != v.shape[1]:
        raise ValueError(
            f"hand_parts must have one id per vertex ({v.shape[1]}), got {parts.shape[0]}"
        )
    bsz = max(p.shape[0], v.shape[0])
    idx = nearest_vertex(p.expand(bsz, -1, -1), v.to(p.dtype).expand(bsz, -1, -1))
    out = parts[idx]
    return out if (bp or bv) else out[0]


# ----------------------------------------------------------------------------------------------
# Spreading point-contact labels onto the object samples
# ----------------------------------------------------------------------------------------------


@runtime_checkable
class ContactLike(Protocol):
    """What ``spread_forces`` needs of a point contact (``forcegrasp.model.labelling.types.Contact``
    has it): ``point`` (3,) metres; ``frame`` (3, 3) rows (normal, t1, t2) whose normal is the
    direction of the hand's push INTO the object; ``normal_force`` newtons; ``part`` 0..15."""

    point: Any
    frame: Any
    normal_force: float
    part: int


@dataclass(frozen=True)
class PointContact:
    """A plain point contact for ``spread_forces``.

    Attributes:
        point: (3,) metres.
        normal_force: newtons, >= 0.
        part: hand part 0..15.
        push: (3,) unit direction of the hand's push into the object (= minus the object's outward
            normal there), or None (then no facing check is made for this contact).
    """

    point: np.ndarray
    normal_force: float
    part: int
    push: np.ndarray | None = None


def _contact_arrays(
    contacts: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """points (J,3), forces (J,), parts (J,), push (J,3), has_push (J,) from the accepted forms."""
    if hasattr(contacts, "contacts"):  # a ForceLabel
        contacts = contacts.contacts
    pts, fs, ps, push, has = [], [], [], [], []
    for c in contacts:
        if isinstance(c, ContactLike) or hasattr(c, "frame"):
            point, force, part = c.point, c.normal_force, c.part
            frame = np.asarray(c.frame, dtype=np.float64).reshape(3, 3)
            d: np.ndarray | None = frame[0]
        elif isinstance(c, PointContact):
            point, force, part, d = c.point, c.normal_force, c.part, c.push
        else:  # a tuple (point, normal_force, part[, push])
            t = tuple(c)
            if len(t) not in (3, 4):
                raise ValueError("a contact tuple is (point, normal_force, part[, push direction])")
            point, force, part = t[0], t[1], t[2]
            d = None if len(t) == 3 or t[3] is None else np.asarray(t[3], dtype=np.float64)
        f = float(force)
        if not (math.isfinite(f) and f >= 0):
            raise ValueError(f"normal_force must be finite and >= 0, got {force}")
        if not 0 <= int(part) < NUM_PARTS:
            raise ValueError(f"part must be in 0..15, got {part}")
        pts.append(np.asarray(point, dtype=np.float64).reshape(3))
        fs.append(f)
        ps.append(int(part))
        if d is None:
            push.append(np.zeros(3))
            has.append(False)
        else:
            dv = np.asarray(d, dtype=np.float64).reshape(3)
            nd = np.linalg.norm(dv)
            push.append(dv / nd if nd > 0 else dv)
            has.append(bool(nd > 0))
    j = len(fs)
    return (
        np.array(pts, dtype=np.float64).reshape(j, 3),
        np.array(fs, dtype=np.float64),
        np.array(ps, dtype=np.int64),
        np.array(push, dtype=np.float64).reshape(j, 3),
        np.array(has, dtype=bool),
    )


@dataclass(frozen=True)
class ForceSpread:
    """The result of spreading point-contact labels.

    Attributes:
        force: (N,) newtons per object point.
        assignment: (N,) index of the label contact each point belongs to (-1: none).
        affinity_size: (J,) ``|A_j|``.
        merged_into: (J,) for contacts with an empty affinity set, the contact whose set received
            their force (-1: none or not needed).
        dropped_force: newtons of label force that found no valid point at all.
    """

    force: np.ndarray
    assignment: np.ndarray
    affinity_size: np.ndarray
    merged_into: np.ndarray
    dropped_force: float


def spread_forces_detailed(
    obj_points: np.ndarray,
    obj_normals: np.ndarray,
    contact: np.ndarray,
    part: np.ndarray,
    contacts: Iterable[Any] | Any,
    threshold: float = SPREAD_THRESHOLD,
    facing_cos: float = SPREAD_FACING_COS,
    merge_orphans: bool = True,
) -> ForceSpread:
    """Spread point-contact normal forces onto the object samples (the paper's ``F_i = N_j/|A_j|``).

    A point ``i`` is VALID for label contact ``j`` when (protocol): its contact likelihood exceeds
    ``threshold`` (0.11), its nearest hand part is the contact's part, and its outward normal faces
    the contact: ``n_i . (-push_j) > facing_cos`` (push_j = the contact frame's normal, pointing
    from the hand into the object). Each point is given to the NEAREST label contact (Euclidean)
    among those it is valid for; ``A_j`` is the set of points given to ``j`` and each gets
    ``N_j / |A_j|``.

    The paper is silent on contacts whose ``A_j`` ends up empty (MuJoCo often reports several
    contacts at nearly the same place: the nearest one takes all the points). With
    ``merge_orphans`` (default) such a contact's force is added, evenly, to the affinity set that
    owns its nearest valid point, so the total label force is kept on the map. A contact with no
    valid point at all is dropped (reported in ``dropped_force``).

    Args:
        obj_points: (N, 3) metres. obj_normals: (N, 3) unit outward normals.
        contact: (N,) contact likelihood. part: (N,) nearest hand part per point (0..15).
        contacts: label contacts: a ``ForceLabel`` (``.contacts``), or an iterable of objects with
            ``point``, ``frame``, ``normal_force``, ``part`` (``ContactLike``), ``PointContact``s, or
            tuples ``(point (3,), normal_force N, part[, push (3,)])``.
        threshold: contact-likelihood threshold of valid points.
        facing_cos: cosine threshold of the facing test (``SPREAD_FACING_COS``).
        merge_orphans: see above.
    Returns:
        ``ForceSpread``.
    """
    x = np.asarray(obj_points, dtype=np.float64)
    nrm = np.asarray(obj_normals, dtype=np.float64)
    cl = np.asarray(contact, dtype=np.float64).reshape(-1)
    pt = np.asarray(part).astype(np.int64).reshape(-1)
    npts = x.shape[0]
    if x.shape != (npts, 3) or nrm.shape != (npts, 3) or cl.shape != (npts,) or pt.shape != (npts,):
        raise ValueError("obj_points, obj_normals (N, 3), contact (N,) and part (N,) must agree")
    cp, cf, cpart, push, has = _contact_arrays(contacts)
    nc = len(cf)
    force = np.zeros(npts)
    assign = np.full(npts, -1, dtype=np.int64)
    if nc == 0 or npts == 0:
        return ForceSpread(force, assign, np.zeros(nc, np.int64), np.full(nc, -1), float(cf.sum()))
    facing = (nrm @ (-push).T > facing_cos) | ~has[None, :]  # (N, J)
    valid = (cl[:, None] > threshold) & (pt[:, None] == cpart[None, :]) & facing
    dist = np.linalg.norm(x[:, None, :] - cp[None, :, :], axis=-1)
    dmask = np.where(valid, dist, np.inf)
    nearest = dmask.argmin(axis=1)
    has_any = np.isfinite(dmask.min(axis=1, initial=np.inf))
    assign = np.where(has_any, nearest, -1)
    sizes = np.bincount(assign[assign >= 0], minlength=nc)
    owner_force = cf.copy()
    merged = np.full(nc, -1, dtype=np.int64)
    dropped = 0.0
    for j in np.nonzero(sizes == 0)[0]:
        cand = np.where(valid[:, j] & (assign >= 0), dist[:, j], np.inf)
        if merge_orphans and np.isfinite(cand.min(initial=np.inf)):
            k = int(assign[int(cand.argmin())])
            merged[j] = k
            owner_force[k] += cf[j]
        else:
            dropped += float(cf[j])
        owner_force[j] = 0.0
    live = assign >= 0
    force[live] = owner_force[assign[live]] / sizes[assign[live]]
    return ForceSpread(force, assign, sizes, merged, dropped)


def spread_forces(
    obj_points: np.ndarray,
    obj_normals: np.ndarray,
    contact: np.ndarray,
    part: np.ndarray,
    contacts: Iterable[Any] | Any,
    threshold: float = SPREAD_THRESHOLD,
    facing_cos: float = SPREAD_FACING_COS,
    merge_orphans: bool = True,
) -> np.ndarray:
    """The normal-force map ``F`` (N,) newtons; see ``spread_forces_detailed``."""
    return spread_forces_detailed(
        obj_points, obj_normals, contact, part, contacts, threshold, facing_cos, merge_orphans
    ).force


# ----------------------------------------------------------------------------------------------
# All maps of one grasp
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ContactMaps:
    """The three maps of one grasp on the object samples.

    Attributes:
        contact: (N,) float64 contact likelihood in [0, 1].
        part: (N,) int64 nearest hand part, 0..15.
        force: (N,) float64 normal force, newtons; None when no label contacts were given.
    """

    contact: np.ndarray
    part: np.ndarray
    force: np.ndarray | None = None


def _hand_arrays(hand: Any, b: int) -> tuple[np.ndarray, np.ndarray]:
    if hasattr(hand, "vertices") and hasattr(hand, "parts"):
        v = hand.vertices
        if isinstance(v, torch.Tensor):
            v = v.detach().cpu().double()
            v = v[b] if v.ndim == 3 else v
            return v.numpy(), np.asarray(torch.as_tensor(hand.parts).cpu().numpy(), np.int64)
        return np.asarray(v, dtype=np.float64), np.asarray(hand.parts, dtype=np.int64)
    if isinstance(hand, tuple | list) and len(hand) == 2:
        return np.asarray(hand[0], dtype=np.float64), np.asarray(hand[1], dtype=np.int64)
    raise TypeError("hand must be a HandMesh, a HandOutput or a (vertices (V,3), parts (V,)) pair")


def contact_maps(
    hand: HandMesh | HandOutput | tuple[np.ndarray, np.ndarray],
    points: np.ndarray | GraspObject,
    normals: np.ndarray | None = None,
    contacts: Iterable[Any] | Any | None = None,
    b: int = 0,
) -> ContactMaps:
    """Contact likelihood, part and (with labels) force maps of one grasp.

    Args:
        hand: a ``HandMesh``, a ``HandOutput`` (grasp ``b`` of its batch) or ``(vertices, parts)``,
            in the object's frame, metres.
        points: (N, 3) object samples, metres, or a ``GraspObject`` (its ``points`` and ``normals``).
        normals: (N, 3) unit outward normals (taken from the object when ``points`` is one).
        contacts: label contacts for the force map (see ``spread_forces``), or None.
        b: batch index when ``hand`` is a ``HandOutput``.
    Returns:
        ``ContactMaps``.
    """
    nrm: np.ndarray | None
    if hasattr(points, "points") and hasattr(points, "normals"):
        pts = np.asarray(points.points, dtype=np.float64)
        nrm = np.asarray(points.normals if normals is None else normals, dtype=np.float64)
    else:
        pts = np.asarray(points, dtype=np.float64)
        nrm = None if normals is None else np.asarray(normals, dtype=np.float64)
    verts, parts = _hand_arrays(hand, b)
    if verts.ndim != 2 or verts.shape[1] != 3 or parts.shape != (verts.shape[0],):
        raise ValueError("hand vertices must be (V, 3) with one part id each")
    c = contact_likelihood(torch.from_numpy(pts), torch.from_numpy(verts),
                           None if nrm is None else torch.from_numpy(np.asarray(nrm, np.float64)))  # fmt: skip
    p = nearest_part(torch.from_numpy(pts), torch.from_numpy(verts), torch.from_numpy(parts))
    cn, pn = c.numpy().astype(np.float64), p.numpy().astype(np.int64)
    force = None
    if contacts is not None:
        if nrm is None:
            raise ValueError("spreading forces needs the object normals")
        force = spread_forces(pts, np.asarray(nrm), cn, pn, contacts)
    return ContactMaps(contact=cn, part=pn, force=force)
