"""``load_object``: untrusted mesh in, :class:`GraspObject` in the canonical frame out.

Pipeline: read and check the header (bounded memory) -> parse -> validate (empty, non-finite,
face count) -> repair (see ``repair``) -> degenerate checks (zero area, flat) -> units and size (see
``units``) -> mass properties and centre of mass (see ``mass``) -> rotate gravity to -z -> seeded
area-weighted surface samples.

Frames: the *caller* frame is the file's (in its units); the *body* frame is the caller frame in
metres with the centre of mass at the origin; the *canonical* frame is the body frame rotated so
that gravity points along -z (least rotation). ``to_input`` maps canonical -> caller frame (metres).
The body frame does not depend on gravity, so caches (convex parts, SDF grids) are built there and
shared by every gravity direction of the same mesh.
"""

from __future__ import annotations

import hashlib
import logging
import os
import time
from collections.abc import Sequence
from typing import BinaryIO

import numpy as np
import trimesh

from forcegrasp.model.objects.errors import (
    CorruptMeshError,
    EmptyMeshError,
    NonFiniteMeshError,
    TooManyFacesError,
    ZeroAreaError,
    ZeroVolumeError,
)
from forcegrasp.model.objects.formats import RawMesh, check_header, from_trimesh, parse, read_source
from forcegrasp.model.objects.frame import rotation_to_down, unit_gravity
from forcegrasp.model.objects.mass import mass_properties
from forcegrasp.model.objects.repair import repair_mesh
from forcegrasp.model.objects.types import GraspObject
from forcegrasp.model.objects.units import (
    SIZE_LIMITS_M,
    check_graspable,
    decide_units,
    principal_extents,
)

log = logging.getLogger(__name__)

# Bump when repair/frame logic changes: it is part of every cache key built on content_hash.
PIPELINE_VERSION = "1"
FLAT_RATIO = 1e-6

Source = str | os.PathLike[str] | bytes | bytearray | memoryview | BinaryIO | trimesh.Trimesh


def load_object(
    source: Source,
    gravity: Sequence[float] | np.ndarray = (0.0, 0.0, -1.0),
    units: str = "auto",
    n_samples: int = 2048,
    seed: int = 0,
    max_faces: int = 500_000,
    file_type: str | None = None,
    name: str | None = None,
    size_limits_m: tuple[float, float] = SIZE_LIMITS_M,
) -> GraspObject:
    """Load, check, repair and canonicalise a mesh.

    Args:
        source: a path, the file's bytes (give ``file_type`` unless the format can be sniffed), a
            binary file object, or a ``trimesh.Trimesh`` (taken in the caller's units).
        gravity: (3,) gravity direction in the caller's frame (any length > 0).
        units: ``"auto"`` (metres, or millimetres when the mesh is larger than 2 units), ``"m"``
            or ``"mm"``.
        n_samples: number of surface samples (``points``, ``normals``).
        seed: seed of the surface sampling.
        max_faces: largest accepted triangle count (checked on the header before parsing).
        file_type: ``"obj"``, ``"stl"``, ``"ply"``, ``"off"``, ``"glb"`` or ``"gltf"``.
        name: label for the object (default: the file stem).
        size_limits_m: accepted range of the largest principal dimension, metres.

    Raises:
        MeshError: a subclass with a stable ``code`` for each kind of bad input.
        FileNotFoundError: ``source`` is a path that does not exist.
    """
    t0 = time.perf_counter()
    g_unit = unit_gravity(gravity)
    if units not in ("auto", "m", "mm"):
        raise ValueError(f"units must be 'auto', 'm' or 'mm', not {units!r}")
    if n_samples < 1:
        raise ValueError(f"n_samples must be positive, got {n_samples}")
    raw = read_raw(source, file_type=file_type, max_faces=max_faces)
    validate_raw(raw, max_faces)
    content_hash = geometry_hash(raw.vertices, raw.faces)

    with np.errstate(invalid="ignore", divide="ignore"):  # trimesh divides by zero volume
        try:
            mesh_in, report = repair_mesh(raw.vertices, raw.faces)
        except MemoryError:
            raise
        except Exception as e:  # a pathological mesh must be a 4xx for the service, not a 500
            log.info("repair failed: %s: %s", type(e).__name__, e)
            raise CorruptMeshError(
                f"the mesh could not be repaired ({len(raw.faces)} faces, {len(raw.vertices)} "
                "vertices): its faces do not form a surface the repair steps can work on"
            ) from e
    if len(mesh_in.faces) == 0 or mesh_in.area <= 0:
        raise ZeroAreaError("after removing degenerate faces no surface is left")
    extents_in = principal_extents(mesh_in.vertices)
    if extents_in[2] <= FLAT_RATIO * extents_in[0]:
        raise ZeroVolumeError(
            "the mesh is flat (all vertices on a plane): it encloses no volume",
            principal_extents=extents_in.tolist(),
        )
    units_detected, scale = decide_units(float(extents_in[0]), units)
    check_graspable(float(extents_in[0]) * scale, units_detected, units, size_limits_m)

    mesh_m = trimesh.Trimesh(np.asarray(mesh_in.vertices) * scale, mesh_in.faces, process=False)
    mass = mass_properties(mesh_m, report.watertight)
    rot = rotation_to_down(g_unit)  # body -> canonical
    verts_c = (np.asarray(mesh_m.vertices) - mass.com_input_m) @ rot.T
    mesh_c = trimesh.Trimesh(verts_c, np.asarray(mesh_m.faces), process=False)
    to_input = np.eye(4)
    to_input[:3, :3] = rot.T
    to_input[:3, 3] = mass.com_input_m
    points, normals = sample_surface(mesh_c, n_samples, seed)

    return GraspObject(
        mesh=mesh_c,
        points=points,
        normals=normals,
        to_input=to_input,
        scale_to_metres=scale,
        units_detected=units_detected,
        gravity_input=g_unit,
        content_hash=content_hash,
        name=name or raw.name,
        mass=mass.rotated(rot),
        watertight=report.watertight,
        repairs=report.as_dict(),
        faces_input=len(raw.faces),
        file_type=raw.file_type,
        load_seconds=time.perf_counter() - t0,
    )


def read_raw(source: Source, file_type: str | None = None, max_faces: int = 500_000) -> RawMesh:
    """Read ``source`` into unrepaired arrays, with the header checks of ``formats``."""
    if isinstance(source, trimesh.Trimesh):
        return from_trimesh(source, None)
    if isinstance(source, trimesh.Scene):
        return from_trimesh(source.to_mesh(), None)
    data, ft, name, path = read_source(source, file_type, max_faces)
    check_header(data, ft, max_faces, path.parent if path is not None else None)
    return parse(data, ft, path, name)


def validate_raw(raw: RawMesh, max_faces: int) -> None:
    """Empty, too many faces, non-finite, zero-size checks on parsed arrays."""
    if len(raw.faces) == 0 or len(raw.vertices) == 0:
        raise EmptyMeshError("the mesh has no triangles", n_vertices=len(raw.vertices))
    if len(raw.faces) > max_faces:
        raise TooManyFacesError(
            f"{len(raw.faces)} faces, more than the limit of {max_faces}",
            n_faces=len(raw.faces),
            max_faces=max_faces,
        )
    bad = ~np.isfinite(raw.vertices).all(axis=1)
    if bad.any():
        raise NonFiniteMeshError(
            f"{int(bad.sum())} of {len(raw.vertices)} vertices have NaN or infinite coordinates",
            n_bad=int(bad.sum()),
        )
    referenced = np.zeros(len(raw.vertices), dtype=bool)
    referenced[raw.faces.reshape(-1)] = True
    used = raw.vertices[referenced]
    with np.errstate(over="ignore", invalid="ignore"):
        span = np.ptp(used, axis=0)
    if not np.isfinite(span).all() or not np.isfinite(np.linalg.norm(span)):
        raise NonFiniteMeshError("coordinates are too large to compute with", span=span.tolist())
    if span.max() <= 0:
        raise ZeroAreaError("all vertices coincide: the surface has no area")


def geometry_hash(vertices: np.ndarray, faces: np.ndarray) -> str:
    """sha256 of the raw geometry (float64 vertices, int64 faces) and the pipeline version."""
    h = hashlib.sha256(PIPELINE_VERSION.encode())
    h.update(np.ascontiguousarray(vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(faces, dtype="<i8").tobytes())
    return h.hexdigest()


def sample_surface(mesh: trimesh.Trimesh, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` area-weighted surface samples ``(n, 3) float32`` and their face normals ``(n, 3)``.

    Deterministic for a given mesh and seed (numpy ``default_rng``): faces by the area CDF, then a
    uniform point in the triangle (square-root barycentric mapping).
    """
    rng = np.random.default_rng(seed)
    area = np.asarray(mesh.area_faces, dtype=np.float64)
    cdf = np.cumsum(area)
    fid = np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right")
    fid = np.minimum(fid, len(area) - 1)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    tri = np.asarray(mesh.triangles)[fid]
    pts = (1 - s)[:, None] * tri[:, 0] + (s * (1 - r2))[:, None] * tri[:, 1]
    pts += (s * r2)[:, None] * tri[:, 2]
    normals = np.asarray(mesh.face_normals)[fid]
    return pts.astype(np.float32), normals.astype(np.float32)
