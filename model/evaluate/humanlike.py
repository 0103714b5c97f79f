"""Does a grasp hold the way a hand holds? Two per-grasp checks and their shares over a set.

- **Tray pose**: the palm's centroid lies below the object's centre of mass and the palm faces
  within 60 degrees of up, both in the world frame of the test (canonical frame: up = +z, the
  centre of mass at ``com``). The object rests on an upturned hand instead of being held.
- **Pad opposition**: the thumb's distal pad and the distal pad of another finger both touch the
  object (a vertex of the part within ``contact_mm`` of the surface or inside it), and the object's
  surface normals at the two contacts are more than 90 degrees apart (dot product < 0): the two
  pads push from opposite sides. The contact of a part is its vertex with the least signed distance;
  its normal is the normal of the object face closest to that vertex. A "pad" contact must touch
  with the palmar side: the hand's vertex normal there points into the object (dot with the
  object normal < 0).

Palm centroid: the mean of the palm part's (part 0) vertices. Palm normal: ``s x f`` of the posed
joints (``f`` wrist to middle base, ``s`` pinky base to index base orthogonalised against ``f``),
out of the palm for a right hand, as ``forcegrasp.model.optimize.preshapes.hand_frame`` defines it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from forcegrasp.model.evaluate.inputs import EvalObject, ObjectLike, as_eval_object, as_hand_meshes
from forcegrasp.model.hand.constants import FINGER_DISTAL_PART, FINGER_JOINTS
from forcegrasp.model.hand.types import HandMesh

TRAY_MAX_ANGLE_DEG = 60.0
PAD_CONTACT_MM = 5.0
THUMB_PAD = FINGER_DISTAL_PART["thumb"]
FINGER_PADS: tuple[int, ...] = tuple(
    FINGER_DISTAL_PART[f] for f in ("index", "middle", "ring", "pinky")
)


@dataclass(frozen=True)
class HumanlikeScore:
    """Per-grasp verdicts.

    Attributes:
        tray: the grasp is a tray pose (module docstring).
        pad_opposition: the thumb pad opposes another finger pad.
        palm_up_deg: angle between the palm normal and up, degrees.
        palm_height_m: height of the palm centroid above the centre of mass along up, metres.
        opposing_pads: the finger pads (part ids) that oppose the thumb pad.
    """

    tray: bool
    pad_opposition: bool
    palm_up_deg: float
    palm_height_m: float
    opposing_pads: tuple[int, ...] = ()


def palm_normal(joints: np.ndarray) -> np.ndarray:
    """(3,) unit normal out of the palm from (21, 3) posed joints."""
    j = np.asarray(joints, dtype=np.float64)
    f = j[FINGER_JOINTS["middle"][0]] - j[0]
    f = f / max(np.linalg.norm(f), 1e-12)
    s = j[FINGER_JOINTS["index"][0]] - j[FINGER_JOINTS["pinky"][0]]
    s = s - (s @ f) * f
    s = s / max(np.linalg.norm(s), 1e-12)
    n = np.cross(s, f)
    return n / max(np.linalg.norm(n), 1e-12)


def _vertex_normals(v: np.ndarray, faces: np.ndarray) -> np.ndarray:
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    out = np.zeros_like(v)
    for k in range(3):
        np.add.at(out, faces[:, k], fn)
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)


def _pad_contacts(
    hand: HandMesh, eobj: EvalObject, parts: Sequence[int], contact_m: float
) -> dict[int, np.ndarray]:
    """Part id -> unit object normal at its contact, for the parts of ``parts`` that touch
    with their palmar side."""
    import igl

    mesh = eobj.mesh
    pr = np.asarray(hand.parts)
    v = np.asarray(hand.vertices, dtype=np.float64)
    sel = np.flatnonzero(np.isin(pr, list(parts)))
    if sel.size == 0:
        return {}
    s, fi, _ = igl.signed_distance(
        np.ascontiguousarray(v[sel]),
        np.ascontiguousarray(mesh.vertices, dtype=np.float64),
        np.ascontiguousarray(mesh.faces, dtype=np.int64),
        sign_type=igl.SignedDistanceType.SIGNED_DISTANCE_TYPE_FAST_WINDING_NUMBER,
    )[:3]
    s = np.asarray(s, dtype=np.float64)
    fi = np.asarray(fi, dtype=np.int64)
    hn = _vertex_normals(v, np.asarray(hand.faces, dtype=np.int64))[sel]
    fnorm = np.asarray(mesh.face_normals, dtype=np.float64)
    out: dict[int, np.ndarray] = {}
    for h in parts:
        m = pr[sel] == h
        if not m.any():
            continue
        i = np.flatnonzero(m)[np.argmin(s[m])]
        if s[i] > contact_m:
            continue
        n_obj = fnorm[fi[i]]
        if float(hn[i] @ n_obj) >= 0.0:  # touching with the back of the finger
            continue
        out[int(h)] = n_obj
    return out


def humanlike_score(
    hand: HandMesh,
    obj: ObjectLike | EvalObject,
    up: Sequence[float] = (0.0, 0.0, 1.0),
    contact_mm: float = PAD_CONTACT_MM,
) -> HumanlikeScore:
    """Tray and pad-opposition verdicts of one grasp (canonical frame; ``up`` = minus gravity)."""
    eobj = as_eval_object(obj)
    u = np.asarray(up, dtype=np.float64)
    u = u / np.linalg.norm(u)
    v = np.asarray(hand.vertices, dtype=np.float64)
    palm = v[np.asarray(hand.parts) == 0]
    centroid = palm.mean(0) if len(palm) else v.mean(0)
    height = float((centroid - eobj.com) @ u)
    n = palm_normal(hand.joints)
    ang = float(np.degrees(np.arccos(np.clip(n @ u, -1.0, 1.0))))
    tray = height < 0.0 and ang <= TRAY_MAX_ANGLE_DEG
    pads = _pad_contacts(hand, eobj, (THUMB_PAD,) + FINGER_PADS, contact_mm / 1000.0)
    opp: tuple[int, ...] = ()
    if THUMB_PAD in pads:
        nt = pads[THUMB_PAD]
        opp = tuple(h for h in FINGER_PADS if h in pads and float(nt @ pads[h]) < 0.0)
    return HumanlikeScore(tray, bool(opp), ang, height, opp)


def humanlike_scores(
    hands: Any, obj: ObjectLike | EvalObject, up: Sequence[float] = (0.0, 0.0, 1.0)
) -> list[HumanlikeScore]:
    """:func:`humanlike_score` of each grasp of ``hands`` (``HandMesh``, ``HandOutput``, sequence)."""
    meshes, _ = as_hand_meshes(hands)
    eobj = as_eval_object(obj)
    return [humanlike_score(h, eobj, up) for h in meshes]


def shares(scores: Sequence[HumanlikeScore]) -> dict[str, float]:
    """Percent of tray poses and of pad opposition over ``scores`` (NaN for an empty list)."""
    n = len(scores)
    if n == 0:
        return {"tray_pct": float("nan"), "pad_opposition_pct": float("nan")}
    return {
        "tray_pct": 100.0 * sum(s.tray for s in scores) / n,
        "pad_opposition_pct": 100.0 * sum(s.pad_opposition for s in scores) / n,
    }


__all__ = [
    "HumanlikeScore",
    "humanlike_score",
    "humanlike_scores",
    "palm_normal",
    "shares",
]
