"""Terms of a grip as a hand grips: pad opposition and a controlled squeeze (batched torch).

- Opposition: the thumb pad's contact and a finger pad's contact lie on opposite sides of the
  object. With ``p_t, n_t`` the thumb pad's deepest vertex and the object's outward normal there,
  and ``p_f, n_f`` the same for a finger pad, the direction ``u = (p_f - p_t) / |p_f - p_t|`` from
  thumb to finger points into the object at the thumb (``u . -n_t`` near 1) and out of it at the
  finger (``u . n_f`` near 1) when they oppose; on a tray (both pads under the object) both are
  near 0. The term is ``relu(margin - (u . -n_t + u . n_f) / 2)`` for the best opposing finger
  pad, with the normals held (no gradient through them), so it moves the contacts.
- Squeeze: the squeezing parts are pulled to a depth ``d`` inside the surface (the per-part least
  signed distance towards ``-d``), and their vertices are not penalised down to ``d``; the whole
  hand is penalised past a hard cap.
- Balance: a static hand holds an object only through the forces of its penetration, roughly the
  depth at each penetrating vertex along the object's inward normal. When these do not cancel
  (apart from carrying the weight) the squeeze shoots the object out in the first milliseconds of
  a hold test. The balance is ``|sum_v d_v n_v - w g| / (sum_v d_v + eps)``: the net of the
  depth-weighted outward normals, less the weight's share ``w`` (metres of summed depth) along the
  gravity direction ``g``, over the summed depth (0 for a squeeze that cancels, 1 for one that all
  pushes one way).
- Enclosure: an object in a static hand is held by its penetration; it escapes along any direction
  ``d`` in which no penetrating contact pushes back, that is where ``n_v . d <= 0`` for every
  penetrating hand vertex ``v`` (``n_v`` the object's outward normal there). The enclosure is
  ``min_d max_v n_v . d`` over directions ``d`` on the sphere: positive when the penetration's
  normals span every direction (the squeeze cages the object), -1 with no penetration. Measured on
  96 grasps of training objects, it separated the grasps that held 1 s in MuJoCo from those that
  fell with AUC 0.88 (0.90 for PyBullet's 1 s test, 0.97 for all six gravity directions); the
  same minimum over the directions within 60 degrees of gravity (``gravity_enclosure``), 0.92 for
  MuJoCo's 1 s hold.

Normals are the object SDF's gradient (``obj.sdf``, a trilinear grid) by central differences.
"""

from __future__ import annotations

import torch

from forcegrasp.model.hand.constants import FINGER_DISTAL_PART, NUM_PARTS
from forcegrasp.model.optimize import losses as L
from forcegrasp.model.optimize.preshapes import PRESHAPES

THUMB_PAD = FINGER_DISTAL_PART["thumb"]
FINGER_PADS: tuple[int, ...] = tuple(
    FINGER_DISTAL_PART[f] for f in ("index", "middle", "ring", "pinky")
)


def sdf_normals(obj, points: torch.Tensor, h: float = 1e-3) -> torch.Tensor:
    """(..., 3) unit outward normals of the object SDF at ``points`` (..., 3), no gradient."""
    with torch.no_grad():
        p = points.detach().reshape(-1, 3)
        eye = torch.eye(3, dtype=p.dtype) * h
        q = torch.cat([p[:, None] + eye[None], p[:, None] - eye[None]], dim=1).reshape(1, -1, 3)
        v = obj.sdf(q).reshape(-1, 6)
        g = v[:, :3] - v[:, 3:]
        g = g / g.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    return g.reshape(points.shape)


def part_deepest(
    vertices: torch.Tensor, sdf: torch.Tensor, parts: torch.Tensor, part_ids: tuple[int, ...]
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per part of ``part_ids``: its vertex of least signed distance.

    Args:
        vertices: (B, V, 3); sdf: (B, V); parts: (V,) long.

    Returns:
        points (B, P, 3) (differentiable in ``vertices``) and their signed distances (B, P).
    """
    pts, vals = [], []
    for h in part_ids:
        idx = torch.nonzero(parts == h).reshape(-1)
        s = sdf[:, idx]
        k = s.detach().argmin(dim=1)
        vi = idx[k]
        pts.append(vertices[torch.arange(vertices.shape[0]), vi])
        vals.append(s[torch.arange(s.shape[0]), k])
    return torch.stack(pts, dim=1), torch.stack(vals, dim=1)


def pad_contacts(
    obj, vertices: torch.Tensor, sdf: torch.Tensor, parts: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The thumb pad's and the four finger pads' deepest vertices (B, 5, 3) (differentiable),
    their signed distances (B, 5) and the object's outward normals there (B, 5, 3, no gradient):
    what :func:`opposition_term` and :func:`antipode_term` read. Compute it once per step and
    pass it to both as ``pads``."""
    pts, vals = part_deepest(vertices, sdf, parts, (THUMB_PAD,) + FINGER_PADS)
    return pts, vals, sdf_normals(obj, pts)


def opposition_masks(types: list[str]) -> torch.Tensor:
    """(B, 4) which finger pads (index, middle, ring, pinky) may oppose the thumb, per grasp type:
    the pre-shape's distal contact parts (all four for types that list none)."""
    m = torch.zeros(len(types), len(FINGER_PADS), dtype=torch.bool)
    for b, t in enumerate(types):
        cp = set(PRESHAPES[t].contact_parts)
        for k, h in enumerate(FINGER_PADS):
            m[b, k] = h in cp
        if not m[b].any():
            m[b] = True
    return m


def opposition_term(
    obj,
    vertices: torch.Tensor,
    sdf: torch.Tensor,
    parts: torch.Tensor,
    finger_mask: torch.Tensor,
    margin: float = 0.7,
    near_m: float = 0.01,
    pads: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The opposition term (module docstring), (B,), and the opposition score (B,) in [-1, 1].

    Only pads within ``near_m`` of the surface count (a far pad's nearest surface normal says
    nothing about where it will touch; the attraction term brings it first); with none, the score
    is -1 and the term a constant.

    Args:
        finger_mask: (B, 4) finger pads allowed to oppose (``opposition_masks``).
        pads: :func:`pad_contacts` of these vertices, when the caller has it already.
    """
    pts, vals, nrm = pad_contacts(obj, vertices, sdf, parts) if pads is None else pads
    near = vals.detach() < near_m
    finger_mask = finger_mask & near[:, 1:] & near[:, :1]
    pt, nt = pts[:, :1], nrm[:, :1]
    pf, nf = pts[:, 1:], nrm[:, 1:]
    u = pf - pt
    u = u / u.norm(dim=-1, keepdim=True).clamp(min=1e-6)
    score = 0.5 * ((u * -nt).sum(-1) + (u * nf).sum(-1))  # (B, 4)
    score = torch.where(finger_mask, score, torch.full_like(score, -1.0))
    best = score.max(dim=1).values
    return torch.relu(margin - best), best.detach()


def antipode_term(
    obj,
    vertices: torch.Tensor,
    sdf: torch.Tensor,
    parts: torch.Tensor,
    finger_mask: torch.Tensor,
    near_m: float = 0.01,
    reach_m: float = 0.12,
    step_m: float = 0.002,
    pads: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
    mode: str = "both",
) -> torch.Tensor:
    """Pull the thumb pad and a finger pad onto each other's antipodes, (B,) centimetres.

    The antipode of a pad near the surface is where the ray from its deepest vertex along the
    inward normal there leaves the object (sampled every ``step_m`` up to ``reach_m``). A pad at
    the antipode of another faces it across the object on the opposite face, with the line
    between them along both normals: the pinch that two flat pads make, which holds in the
    static-hand simulators (``benchmarks/results/span_trial``). Two faces of an edge pass the
    90-degree opposition check, yet push the object the same way. The term is the least, over
    the allowed finger pads, of the distance of the finger pad to the thumb pad's antipode, or of
    the thumb pad to the finger pad's antipode (whichever pad is within ``near_m`` of the
    surface anchors; often the thumb is the one left centimetres away). Antipodes and normals are
    held (no gradient): the term moves the other pad. Zero when no pair has an anchor.

    Args:
        vertices: (B, V, 3); sdf: (B, V); parts: (V,) long.
        finger_mask: (B, 4) finger pads allowed to oppose (``opposition_masks``).
        pads: :func:`pad_contacts` of these vertices, when the caller has it already.
        mode: ``"both"`` (either pad may anchor), ``"finger"`` (only the thumb anchors: a finger
            pad is pulled to the thumb's antipode) or ``"thumb"`` (only a finger pad anchors: the
            thumb is pulled to its antipode).
    """
    if mode not in ("both", "finger", "thumb"):
        raise ValueError(f"unknown antipode mode {mode!r}: 'both', 'finger' or 'thumb'")
    pts, vals, nrm = pad_contacts(obj, vertices, sdf, parts) if pads is None else pads
    bsz, n_pads = pts.shape[:2]
    with torch.no_grad():
        p0 = pts.detach()
        s = torch.arange(1, int(reach_m / step_m) + 1, dtype=p0.dtype) * step_m  # (S,)
        ray = p0[:, :, None] - s[None, None, :, None] * nrm[:, :, None]  # (B, 5, S, 3)
        inside = (obj.sdf(ray.reshape(bsz, -1, 3)) < 0.0).reshape(bsz, n_pads, -1)
        out_after = (torch.cumsum(inside.to(torch.int64), dim=2) > 0) & ~inside
        has = out_after.any(dim=2) & (vals.detach() < near_m)  # (B, 5): an anchor with an exit
        k = out_after.to(torch.int64).argmax(dim=2)  # (B, 5)
        q = torch.gather(ray, 2, k[..., None, None].expand(-1, -1, 1, 3))[:, :, 0]  # (B, 5, 3)
    big = torch.full((bsz, n_pads - 1), 1e3, dtype=pts.dtype)
    # A finger pad to the thumb's antipode, and the thumb to each finger pad's antipode.
    to_thumb_q = (pts[:, 1:] - q[:, :1]).norm(dim=-1)
    to_finger_q = (pts[:, :1] - q[:, 1:]).norm(dim=-1)
    d1 = torch.where(finger_mask & has[:, :1], to_thumb_q, big)
    d2 = torch.where(finger_mask & has[:, 1:], to_finger_q, big)
    pair = {"both": torch.minimum(d1, d2), "finger": d1, "thumb": d2}[mode]
    best = pair.min(dim=1).values
    return torch.where(best < 1e2, best * 100.0, torch.zeros_like(best))


def squeeze_balance(
    obj,
    vertices: torch.Tensor,
    sdf: torch.Tensor,
    g_unit: torch.Tensor,
    weight_depth_m: float = 0.002,
    eps_m: float = 1e-4,
    normals: torch.Tensor | None = None,
) -> torch.Tensor:
    """The balance of the squeeze (module docstring), (B,), differentiable in the depths.

    Args:
        vertices: (B, V, 3) hand vertices, metres; sdf: (B, V) their signed distances (the object's
            SDF, negative inside).
        g_unit: (3,) gravity direction (unit).
        weight_depth_m: the summed vertex depth that carries the object's weight (a fitted scale:
            0.002 m separated held from fallen grasps best on training objects, AUC 0.79 for the
            MuJoCo 1 s hold and 0.85 for PyBullet's).
        eps_m: added to the summed depth, so that a hand that does not penetrate reads about
            ``weight_depth_m / eps_m`` (unbalanced: nothing carries the weight).
        normals: (B, V, 3) ``sdf_normals(obj, vertices)`` when the caller has them already.

    The normals are the SDF's (no gradient); the gradient moves the depths.
    """
    depth = torch.relu(-sdf)
    nrm = sdf_normals(obj, vertices) if normals is None else normals
    net = (depth[..., None] * nrm).sum(1) - weight_depth_m * g_unit.to(depth.dtype)
    return net.norm(dim=-1) / (depth.sum(1) + eps_m)


def sphere_directions(k: int = 256) -> torch.Tensor:
    """(k, 3) unit directions spread evenly over the sphere (a Fibonacci lattice, deterministic)."""
    i = torch.arange(k, dtype=torch.float64) + 0.5
    z = 1.0 - 2.0 * i / k
    r = torch.sqrt((1.0 - z * z).clamp(min=0.0))
    phi = i * torch.pi * (3.0 - 5.0**0.5)
    return torch.stack([r * torch.cos(phi), r * torch.sin(phi), z], dim=1).float()


def enclosure(
    obj,
    vertices: torch.Tensor,
    sdf: torch.Tensor,
    g_unit: torch.Tensor | None = None,
    within_deg: float = 60.0,
    directions: int = 256,
    normals: torch.Tensor | None = None,
) -> torch.Tensor:
    """The enclosure of each hand's penetration (module docstring), (B,) in [-1, 1], no gradient.

    Args:
        vertices: (B, V, 3) metres; sdf: (B, V) their signed distances (negative inside).
        g_unit: (3,) gravity direction; when given, only the escape directions within
            ``within_deg`` of it count (the gravity enclosure).
        directions: directions sampled on the sphere.
        normals: (B, V, 3) ``sdf_normals(obj, vertices)`` when the caller has them already
            (otherwise only the penetrating vertices' are computed).
    """
    d = sphere_directions(directions)
    if g_unit is not None:
        g = g_unit.to(d.dtype) / g_unit.norm().clamp(min=1e-12)
        d = d[d @ g >= float(torch.cos(torch.deg2rad(torch.tensor(within_deg))))]
    out = torch.full((vertices.shape[0],), -1.0)
    with torch.no_grad():
        for b in range(vertices.shape[0]):
            inside = sdf[b] < 0.0
            if not bool(inside.any()):
                continue
            if normals is None:
                n = sdf_normals(obj, vertices[b][inside].float())
            else:
                n = normals[b][inside].float()
            out[b] = (n @ d.T).max(dim=0).values.min()
    return out


def escape_cover_term(
    obj,
    vertices: torch.Tensor,
    sdf: torch.Tensor,
    reach_m: float = 0.001,
    margin: float = 0.2,
    near_m: float = 0.01,
    directions: int = 64,
) -> torch.Tensor:
    """A pull that closes the escape directions of the enclosure (module docstring), (B,).

    For each direction ``d`` on the sphere that no penetrating vertex covers (``max n_v . d`` below
    ``margin``), the hand vertex within ``near_m`` of the surface whose normal covers it
    (``n . d >= margin``) and that is deepest is pulled into the object: ``relu(sdf + reach_m)``,
    averaged over the sphere's directions (the pull is constant until the vertex penetrates and
    the direction is covered, so ``reach_m`` sets only the term's value). Normals and the choice
    of vertex carry no gradient; the depths do.

    Args:
        vertices: (B, V, 3) metres; sdf: (B, V) signed distances (negative inside).
    """
    d = sphere_directions(directions)
    with torch.no_grad():
        s = sdf.detach()
        n = sdf_normals(obj, vertices)  # (B, V, 3)
        cos = n @ d.T  # (B, V, K)
        pen = (s < 0.0)[..., None]
        cover = torch.where(pen, cos, torch.full_like(cos, -2.0)).max(dim=1).values  # (B, K)
        open_dir = cover < margin
        cand = (cos >= margin) & (s < near_m)[..., None]  # (B, V, K)
        key = torch.where(cand, s[..., None].expand_as(cos), torch.full_like(cos, 1e3))
        best = key.argmin(dim=1)  # (B, K): the deepest covering vertex
        use = open_dir & cand.any(dim=1)
    picked = torch.gather(sdf, 1, best)  # (B, K), differentiable
    pull = torch.relu(picked + reach_m) * use
    return pull.sum(1) / float(directions) * 100.0


def squeeze_parts(types: list[str]) -> torch.Tensor:
    """(B, 16) 1.0 for the parts that squeeze: the thumb pad, the pre-shape's finger pads, and the
    palm where the pre-shape puts it in contact."""
    w = torch.zeros(len(types), NUM_PARTS)
    for b, t in enumerate(types):
        cp = set(PRESHAPES[t].contact_parts)
        w[b, THUMB_PAD] = 1.0
        for h in FINGER_PADS + (0,):
            if h in cp:
                w[b, h] = 1.0
    return w


def allowed_depth(
    parts: torch.Tensor, squeeze_w: torch.Tensor, depth_m: float, on: bool
) -> torch.Tensor:
    """(B, V) depth (metres) to which each hand vertex may sink unpenalised (0 before the squeeze)."""
    if not on:
        return torch.zeros(squeeze_w.shape[0], parts.shape[0])
    return squeeze_w[:, parts] * depth_m


def inside_hand_penetration_allowed(
    obj_points: torch.Tensor,
    vertices: torch.Tensor,
    normals: torch.Tensor,
    nearest: torch.Tensor,
    allow_v: torch.Tensor,
    max_depth_m: float = 0.01,
) -> torch.Tensor:
    """``losses.inside_hand_penetration`` with a per-vertex allowance (B, V) metres: an object point
    inside the hand counts only by how much its depth exceeds its nearest vertex's allowance."""
    return L.inside_hand_penetration(
        obj_points, vertices, normals, nearest, max_depth_m=max_depth_m, allow_v=allow_v
    )


__all__ = [
    "FINGER_PADS",
    "THUMB_PAD",
    "allowed_depth",
    "enclosure",
    "escape_cover_term",
    "inside_hand_penetration_allowed",
    "antipode_term",
    "opposition_masks",
    "opposition_term",
    "pad_contacts",
    "part_deepest",
    "sdf_normals",
    "sphere_directions",
    "squeeze_balance",
    "squeeze_parts",
]
