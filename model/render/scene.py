"""What a picture of one grasp shows, as plain arrays (numpy only): hand, object, contacts, keypoints.

Everything is in one frame (the caller's frame of ``grasps.json``, metres). The drawing code
(``.draw``) and the browser viewer (``.viewer``) both take a :class:`GraspScene`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

# A point of a contact map counts as a contact from this likelihood on (maps are in [0, 1]).
CONTACT_THRESHOLD = 0.5
# Below the threshold a point is still drawn when it carries at least this normal force (newtons). A
# generator's decoded force map is positive everywhere (micronewtons away from its contacts), so
# "any force" would draw every point of the object.
FORCE_FLOOR_N = 1e-3


@dataclass
class GraspScene:
    """One grasp, ready to draw.

    Attributes:
        hand_vertices: (V, 3) metres.
        hand_faces: (F, 3) int vertex indices.
        object_vertices: (M, 3) metres.
        object_faces: (G, 3) int.
        gravity: (3,) unit direction.
        hand_parts: (V,) int part id per hand vertex, or None.
        contact_points: (C, 3) metres: object points in contact, or None (no contact map).
        contact_forces: (C,) newtons, normal force at each contact point, or None.
        keypoint_points: (K, 3) metres, or None.
        keypoint_forces: (K,) newtons, or None.
        keypoint_normals: (K, 3) unit outward object normals at the keypoints, or None.
        caption: a short label (object, displacement).
        scores: named numbers shown beside the grasp (e.g. ``displacement_cm``).
    """

    hand_vertices: np.ndarray
    hand_faces: np.ndarray
    object_vertices: np.ndarray
    object_faces: np.ndarray
    gravity: np.ndarray
    hand_parts: np.ndarray | None = None
    contact_points: np.ndarray | None = None
    contact_forces: np.ndarray | None = None
    keypoint_points: np.ndarray | None = None
    keypoint_forces: np.ndarray | None = None
    keypoint_normals: np.ndarray | None = None
    caption: str = ""
    scores: dict[str, Any] = field(default_factory=dict)

    def max_contact_force(self) -> float:
        """The largest contact point force, newtons; 0 when there is none."""
        f = self.contact_forces
        return 0.0 if f is None or not len(f) else float(np.max(f))

    def max_keypoint_force(self) -> float:
        """The largest keypoint force, newtons; 0 when there is none."""
        f = self.keypoint_forces
        return 0.0 if f is None or not len(f) else float(np.max(f))


def unit(v: Any) -> np.ndarray:
    """``v`` (3,) normalised; raises ``ValueError`` for a zero or non-finite vector."""
    a = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(a))
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"not a direction: {a.tolist()}")
    return a / n


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) unit normals of the triangles (right-hand rule); zero for degenerate faces."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 1e-20)


def nearest_face_normals(
    vertices: np.ndarray, faces: np.ndarray, points: np.ndarray, chunk: int = 64
) -> np.ndarray:
    """(K, 3) the normal of the face whose centroid is nearest each of ``points`` (K, 3)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    cent = v[f].mean(axis=1)
    normals = face_normals(v, f)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.zeros_like(p)
    for s in range(0, len(p), chunk):
        d = ((p[s : s + chunk, None, :] - cent[None]) ** 2).sum(-1)
        out[s : s + chunk] = normals[d.argmin(axis=1)]
    return out


def decimate(
    vertices: np.ndarray, faces: np.ndarray, max_faces: int = 12_000
) -> tuple[np.ndarray, np.ndarray]:
    """Fewer triangles for drawing, by vertex clustering on a grid (numpy only).

    Returns ``(vertices, faces)`` unchanged when there are at most ``max_faces`` faces; otherwise
    merges the vertices of each grid cell (the grid refined until the result fits) and drops the
    faces that collapse. The shape stays recognisable; it is for pictures, not for physics.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) <= max_faces:
        return v, f
    lo, hi = v.min(axis=0), v.max(axis=0)
    size = float((hi - lo).max()) or 1.0
    best: tuple[np.ndarray, np.ndarray] | None = None
    for cells in (160, 128, 96, 72, 56, 44, 34, 26, 20):
        cell = size / cells
        key = np.floor((v - lo) / cell).astype(np.int64)
        _, inverse = np.unique(key, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        counts = np.bincount(inverse)
        nv = np.zeros((len(counts), 3))
        np.add.at(nv, inverse, v)
        nv /= counts[:, None]
        nf = inverse[f]
        nf = nf[(nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 0] != nf[:, 2])]
        _, first = np.unique(np.sort(nf, axis=1), axis=0, return_index=True)
        nf = nf[np.sort(first)]
        best = (nv, nf)
        if len(nf) <= max_faces:
            break
    assert best is not None
    return best


def contacts_from_maps(
    points: Any, contact: Any, force: Any, threshold: float = CONTACT_THRESHOLD
) -> tuple[np.ndarray, np.ndarray]:
    """The contact points of a contact map and their normal forces.

    Args:
        points: (N, 3) map points, metres.
        contact: (N,) contact likelihood in [0, 1].
        force: (N,) normal force, newtons.
    Returns:
        ((C, 3) points, (C,) forces) of the points with ``contact >= threshold`` or a force of at
        least ``FORCE_FLOOR_N``.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(contact, dtype=np.float64).reshape(-1)
    fo = np.asarray(force, dtype=np.float64).reshape(-1)
    if not (len(p) == len(c) == len(fo)):
        raise ValueError(f"map lengths differ: {len(p)} points, {len(c)} contact, {len(fo)} force")
    keep = (c >= threshold) | (fo >= FORCE_FLOOR_N)
    return p[keep], fo[keep]


def contacts_by_proximity(
    hand_vertices: np.ndarray,
    object_vertices: np.ndarray,
    object_faces: np.ndarray,
    max_distance_m: float = 0.003,
    samples: int = 20_000,
) -> np.ndarray:
    """(C, 3) hand vertices within ``max_distance_m`` of the object's surface, or behind it, when
    there is no contact map to show (these carry no force).

    The surface is ``samples`` seeded surface points with their face normals (a KD-tree): a
    picture's accuracy (about the sample spacing), fast on large meshes.
    """
    import trimesh
    from scipy.spatial import cKDTree

    mesh = trimesh.Trimesh(np.asarray(object_vertices), np.asarray(object_faces), process=False)
    pts, face_idx = trimesh.sample.sample_surface(mesh, samples, seed=0)
    normals = face_normals(mesh.vertices, mesh.faces)[face_idx]
    hv = np.asarray(hand_vertices, dtype=np.float64)
    dist, nearest = cKDTree(pts).query(hv)
    behind = ((hv - pts[nearest]) * normals[nearest]).sum(axis=1) < 0
    return hv[(dist <= max_distance_m) | (behind & (dist <= 5 * max_distance_m))]


def hand_object_scene(hand: Any, obj: Any, caption: str = "") -> GraspScene:
    """The scene of a posed hand on an object, in the object's canonical frame (gravity -z), its
    contacts found by proximity (:func:`contacts_by_proximity`: no map, no forces).

    Args:
        hand: anything with ``vertices (V, 3)`` metres, ``faces (F, 3)`` and ``parts (V,)``
            (a ``HandMesh``).
        obj: anything with a ``mesh`` (a ``GraspObject``).
        caption: the panel's label.
    """
    hv = np.asarray(hand.vertices, dtype=np.float64)
    ov = np.asarray(obj.mesh.vertices, dtype=np.float64)
    of = np.asarray(obj.mesh.faces, dtype=np.int64)
    return GraspScene(
        hand_vertices=hv,
        hand_faces=np.asarray(hand.faces, dtype=np.int64),
        object_vertices=ov,
        object_faces=of,
        gravity=np.array([0.0, 0.0, -1.0]),
        hand_parts=np.asarray(hand.parts, dtype=np.int64),
        contact_points=contacts_by_proximity(hv, ov, of),
        caption=caption,
    )
