"""Mesh repair: make scanned or hand-made meshes usable as solid objects.

Steps, in order, all with tolerances *relative* to the mesh size (so the result does not depend on
whether the file is in metres or millimetres):

1. drop unreferenced vertices (counted: many of them in a file that is not cut mid-line still
   hint at a face list cut short), merge coincident vertices (within 1e-8 of the bounding-box diagonal);
2. drop degenerate faces (repeated vertex, or zero area) and duplicate faces (same three vertices,
   either winding: a face and its reverse twin form a zero-volume sliver);
3. drop stray components: edge-connected pieces holding less than 0.1 % of the surface area (the
   2-face slivers of the YCB mustard bottle, mug and drill), unless the pieces so removed would add
   up to more than 1 % of the area (then the mesh is a genuine collection of small parts and nothing
   is dropped);
4. fill small holes: each simple boundary loop whose bounding box is under 25 % of the mesh diagonal
   is closed by a fan around its centroid (a large opening, such as the rim of a bowl modelled as a
   single sheet, is kept open: closing it would invent geometry a hand might grasp);
5. make the winding consistent and normals point outward (trimesh's ``fix_normals`` per body; for a
   mesh that is still open, the winding is flipped when its signed volume is negative).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import trimesh

STRAY_AREA_FRACTION = 1e-3
STRAY_TOTAL_LIMIT = 1e-2
HOLE_DIAMETER_FRACTION = 0.25


@dataclass
class RepairReport:
    """What :func:`repair_mesh` changed (counts) and the result's closedness."""

    unreferenced_vertices: int = 0
    merged_vertices: int = 0
    degenerate_faces: int = 0
    duplicate_faces: int = 0
    stray_components: int = 0
    stray_faces: int = 0
    holes_filled: int = 0
    holes_left: int = 0
    winding_flipped: bool = False
    components: int = 1
    watertight: bool = False

    def as_dict(self) -> dict[str, int | bool]:
        return asdict(self)


def repair_mesh(vertices: np.ndarray, faces: np.ndarray) -> tuple[trimesh.Trimesh, RepairReport]:
    """Repair ``vertices (V, 3)``, ``faces (F, 3)``; returns the mesh (same units) and a report.

    The input must have finite coordinates and a non-zero bounding box (checked by the loader).
    """
    report = RepairReport()
    v = np.asarray(vertices, dtype=np.float64)
    centre = 0.5 * (v.min(0) + v.max(0))
    diag = float(np.linalg.norm(v.max(0) - v.min(0)))
    # Work in a unit-diagonal frame so every tolerance is relative.
    mesh = trimesh.Trimesh((v - centre) / diag, np.asarray(faces, dtype=np.int64), process=False)

    n_before = len(mesh.vertices)
    mesh.remove_unreferenced_vertices()
    n_ref = len(mesh.vertices)
    mesh.merge_vertices(merge_tex=True, merge_norm=True, digits_vertex=8)
    report.merged_vertices = n_ref - len(mesh.vertices)
    report.unreferenced_vertices = n_before - n_ref

    f = np.asarray(mesh.faces)
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    keep = ~repeated & (mesh.area_faces > 1e-16)
    report.degenerate_faces = int((~keep).sum())
    mesh.update_faces(keep)
    # Duplicates regardless of winding: keep none of a face/reverse-face pair (a zero-volume
    # sliver), one of a same-winding repeat.
    f = np.sort(np.asarray(mesh.faces), axis=1)
    _, inverse, counts = np.unique(f, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    first = np.zeros(len(f), dtype=bool)
    first[np.unique(inverse, return_index=True)[1]] = True
    keep = first.copy()
    if (counts > 1).any():
        # A group whose members disagree in orientation is a sliver pair: drop it whole.
        normals = mesh.face_normals
        group_sum = np.zeros((len(counts), 3))
        np.add.at(group_sum, inverse, normals)
        sliver = (counts[inverse] > 1) & (
            np.linalg.norm(group_sum[inverse], axis=1) < 0.5 * counts[inverse]
        )
        keep &= ~sliver
    report.duplicate_faces = int((~keep).sum())
    mesh.update_faces(keep)
    mesh.remove_unreferenced_vertices()

    _drop_stray_components(mesh, report)
    _fill_small_holes(mesh, report)

    trimesh.repair.fix_normals(mesh, multibody=True)
    if not mesh.is_watertight and mesh.volume < 0:
        mesh.invert()
        report.winding_flipped = True
    report.watertight = bool(mesh.is_watertight and mesh.is_winding_consistent)
    labels = trimesh.graph.connected_component_labels(
        mesh.face_adjacency, node_count=len(mesh.faces)
    )
    report.components = int(labels.max() + 1) if len(labels) else 0

    out = trimesh.Trimesh(
        np.asarray(mesh.vertices) * diag + centre, np.asarray(mesh.faces), process=False
    )
    return out, report


def _drop_stray_components(mesh: trimesh.Trimesh, report: RepairReport) -> None:
    if len(mesh.faces) == 0:
        return
    labels = trimesh.graph.connected_component_labels(
        mesh.face_adjacency, node_count=len(mesh.faces)
    )
    area = np.bincount(labels, weights=mesh.area_faces)
    total = area.sum()
    stray = area < STRAY_AREA_FRACTION * total
    stray[np.argmax(area)] = False
    if not stray.any() or area[stray].sum() > STRAY_TOTAL_LIMIT * total:
        return
    drop = stray[labels]
    report.stray_components = int(stray.sum())
    report.stray_faces = int(drop.sum())
    mesh.update_faces(~drop)
    mesh.remove_unreferenced_vertices()


def boundary_loops(faces: np.ndarray) -> tuple[list[list[int]], bool]:
    """Closed loops of boundary edges, each ordered so a fan on it matches the faces' winding.

    Returns ``(loops, simple)``; ``simple`` is False when some boundary vertex has more than one
    outgoing boundary edge (a non-manifold boundary; such loops are not returned).
    """
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return [], True
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.sort(directed, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = directed[counts[inv.reshape(-1)] == 1]
    if len(boundary) == 0:
        return [], True
    # Walk the reversed boundary edges b -> a: the fan faces then contain each edge reversed.
    nxt: dict[int, int] = {}
    simple = True
    for a, b in boundary.tolist():
        if b in nxt:
            simple = False
        nxt[b] = a
    loops: list[list[int]] = []
    seen: set[int] = set()
    for start in list(nxt):
        if start in seen:
            continue
        loop = [start]
        seen.add(start)
        cur = nxt[start]
        ok = True
        while cur != start:
            if cur in seen or cur not in nxt or len(loop) > len(nxt):
                ok = False
                break
            loop.append(cur)
            seen.add(cur)
            cur = nxt[cur]
        if ok and len(loop) >= 3:
            loops.append(loop)
    return loops, simple


def _fill_small_holes(mesh: trimesh.Trimesh, report: RepairReport) -> None:
    if mesh.is_watertight:  # cached by trimesh, reused by fix_normals
        return
    loops, _ = boundary_loops(mesh.faces)
    if not loops:
        return
    v = np.asarray(mesh.vertices)
    new_v: list[np.ndarray] = []
    new_f: list[list[int]] = []
    n = len(v)
    for loop in loops:
        pts = v[loop]
        if np.linalg.norm(pts.max(0) - pts.min(0)) > HOLE_DIAMETER_FRACTION:  # unit diagonal
            report.holes_left += 1
            continue
        report.holes_filled += 1
        if len(loop) == 3:
            new_f.append([loop[0], loop[1], loop[2]])
            continue
        c = n + len(new_v)
        new_v.append(pts.mean(0))
        for i in range(len(loop)):
            new_f.append([loop[i], loop[(i + 1) % len(loop)], c])
    if not new_f:
        return
    verts = np.vstack([v, *new_v]) if new_v else v
    faces = np.vstack([np.asarray(mesh.faces), np.asarray(new_f, dtype=np.int64)])
    filled = trimesh.Trimesh(verts, faces, process=False)
    mesh.vertices = filled.vertices
    mesh.faces = filled.faces
