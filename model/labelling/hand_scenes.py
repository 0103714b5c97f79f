"""Grasp scenes with the real hand model, for the labelling's tests and benchmark.

No grasp synthesizer is involved: the hand is placed by simple geometry. Its palm (part 0) is
turned to face a given direction and slid towards the object until the palm is ``gap_m`` from the
surface; for a closed hand each finger is then curled (its mean-pose joint angles scaled up, within
the anatomical limits) until just before it penetrates the object by more than ``max_pen_m``.
These are plausible, repeatable grasps whose physics is easy to predict: an object on an upturned
open palm rests on it; a hand closed round it holds it against sideways gravity, or does not.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from forcegrasp.model.hand.constants import FINGER_JOINTS
from forcegrasp.model.hand.types import HandMesh
from forcegrasp.model.objects.types import GraspObject


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) the smallest rotation taking direction ``a`` to direction ``b``."""
    a = np.asarray(a, dtype=np.float64) / np.linalg.norm(a)
    b = np.asarray(b, dtype=np.float64) / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if np.linalg.norm(v) < 1e-12:
        if c > 0:
            return np.eye(3)
        # Half turn about any axis perpendicular to a.
        p = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(p) < 1e-6:
            p = np.cross(a, [0.0, 1.0, 0.0])
        p /= np.linalg.norm(p)
        return 2.0 * np.outer(p, p) - np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def palm_centre_and_normal(
    mesh: HandMesh, tip_vertex_ids: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Centroid (3,) of the palm part and its unit normal (3,) on the palm side (towards the
    fingertips of the mean, slightly curled pose)."""
    palm = mesh.vertices[mesh.parts == 0]
    c = palm.mean(axis=0)
    n = np.linalg.svd(palm - c)[2][2]
    tips = mesh.vertices[np.asarray(tip_vertex_ids)]
    if np.dot(tips.mean(axis=0) - c, n) < 0:
        n = -n
    return c, n


def moved(mesh: HandMesh, t: np.ndarray) -> HandMesh:
    """``mesh`` after the rigid (4, 4) transform ``t``."""
    r, p = t[:3, :3], t[:3, 3]
    return HandMesh(
        vertices=mesh.vertices @ r.T + p,
        faces=mesh.faces,
        faces_sealed=mesh.faces_sealed,
        parts=mesh.parts,
        joints=mesh.joints @ r.T + p,
    )


def _sdf(obj: GraspObject, pts: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return obj.sdf(torch.as_tensor(pts, dtype=torch.float32)).double().numpy()


def palm_towards(
    layer: Any, obj: GraspObject, facing: np.ndarray, gap_m: float = 0.001
) -> tuple[np.ndarray, torch.Tensor]:
    """Rigid transform (4, 4) putting the mean-pose hand's palm ``gap_m`` from the object, the palm
    facing ``facing`` (e.g. +z: palm up, the object above it), and the mean pose (1, 45)."""
    pose = layer.mean_pose.reshape(1, -1).clone()
    with torch.no_grad():
        mesh = layer(hand_pose=pose).mesh(0)
    c, n = palm_centre_and_normal(mesh, layer.tip_vertex_ids.cpu().numpy())
    up = np.asarray(facing, dtype=np.float64) / np.linalg.norm(facing)
    r = rotation_between(n, up)
    palm = (mesh.vertices[mesh.parts == 0] - c) @ r.T
    lo, hi = 0.0, 0.5  # distance of the palm centre from the object's centre of mass along -up
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if _sdf(obj, palm - mid * up).min() < gap_m:
            lo = mid
        else:
            hi = mid
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = -r @ c - hi * up
    return t, pose


def curl_fingers(
    layer: Any,
    obj: GraspObject,
    t: np.ndarray,
    pose: torch.Tensor,
    max_pen_m: float = 0.0015,
    scales: np.ndarray | None = None,
) -> torch.Tensor:
    """Per finger, the most curled pose (mean-pose angles x s, s in ``scales``, clamped to the
    limits) before the finger penetrates the object by more than ``max_pen_m``. Returns (1, 45)."""
    ss = np.linspace(0.0, 3.5, 36) if scales is None else np.asarray(scales)
    lower, upper = layer.pose_lower, layer.pose_upper
    base = pose.reshape(1, -1)
    best = base.clone()
    parts = layer.parts.cpu().numpy()
    for joints in FINGER_JOINTS.values():
        idx = np.concatenate([np.arange(3 * (j - 1), 3 * j) for j in joints])
        cand = base.repeat(len(ss), 1)
        scaled = torch.as_tensor(ss, dtype=base.dtype)[:, None] * base[:, idx]
        cand[:, idx] = torch.clamp(scaled, lower[idx], upper[idx])
        with torch.no_grad():
            verts = layer(hand_pose=cand).vertices.double().numpy()
        verts = verts[:, np.isin(parts, joints)] @ t[:3, :3].T + t[:3, 3]
        depth = _sdf(obj, verts.reshape(-1, 3)).reshape(len(ss), -1).min(axis=1)
        bad = np.flatnonzero(depth < -max_pen_m)
        k = max(0, int(bad[0]) - 1) if bad.size else len(ss) - 1
        best[0, idx] = cand[k, idx]
    return best


@dataclass
class HandScene:
    """A real-hand grasp scene: ``hand`` in the object's canonical frame, and the gravity to use
    (``gravity_mps2``: the acceleration, m/s^2)."""

    name: str
    hand: HandMesh
    obj: GraspObject
    gravity_mps2: tuple[float, float, float]
    hand_pose: torch.Tensor  # (1, 45)
    transform: np.ndarray  # (4, 4): canonical hand = transform applied to layer(hand_pose)


def hand_scene(
    layer: Any,
    obj: GraspObject,
    name: str,
    closed: bool,
    facing: tuple[float, float, float] = (0.0, 0.0, 1.0),
    gravity_mps2: tuple[float, float, float] = (0.0, 0.0, -9.81),
) -> HandScene:
    """The hand with its palm ``facing`` the object (open, or with fingers curled round it)."""
    t, pose = palm_towards(layer, obj, np.asarray(facing))
    if closed:
        pose = curl_fingers(layer, obj, t, pose)
    with torch.no_grad():
        mesh = moved(layer(hand_pose=pose).mesh(0), t)
    return HandScene(name, mesh, obj, gravity_mps2, pose, t)


def standard_scenes(layer: Any, objects: dict[str, GraspObject]) -> list[HandScene]:
    """For each object: open palm up (it rests), closed palm up (cradled), closed with gravity
    sideways along the palm (held only by the fingers' grip), closed palm down (hanging)."""
    out: list[HandScene] = []
    for name, obj in objects.items():
        out.append(hand_scene(layer, obj, f"{name}/open-palm-up", closed=False))
        out.append(hand_scene(layer, obj, f"{name}/closed-palm-up", closed=True))
        out.append(
            hand_scene(
                layer, obj, f"{name}/closed-sideways", closed=True, gravity_mps2=(9.81, 0.0, 0.0)
            )
        )
        out.append(
            hand_scene(layer, obj, f"{name}/closed-palm-down", closed=True, facing=(0.0, 0.0, -1.0))
        )
    return out
