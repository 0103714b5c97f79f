"""The MuJoCo scene of one grasp, built in code (``mujoco.MjSpec``; no file is written).

The authors' settings (``shared/PROTOCOL.md``, "Force labelling in simulation"):

- hand: 16 static parts, each the convex hull of the hand vertices whose part id is that part;
- object: a free body made of its convex decomposition, 1 kg, inertia from the mesh, centre of mass
  at the origin, free-joint damping 1;
- contacts: friction "1 0.5 0.01", solref "0.02 <dampratio>", solimp "0.7 0.95 0.006 0.5 2",
  margin 0.003 m; timestep 1 ms, multiccd on, gravity as given (default (0, 0, -9.81) m/s^2).

Friction, solref and solimp are set alike on the hand's and the object's geoms, so MuJoCo's mixing
of the two geoms' values leaves them as given: the searched damping ratio is the contact's own. (The
authors left the object's geoms at MuJoCo's defaults, which MuJoCo averages with the hand's.) The
margin is set on the hand geoms only, see ``PhysicsParams.margin_m``.

Part ids are tracked explicitly in ``Scene.geom_part`` (MuJoCo geom id -> hand part id) instead of
being inferred from geom order: the authors' public code swapped the ring and little-finger ids
between its geom ids and its part ids, and a table keyed by geom id makes that impossible.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from forcegrasp.model.gravity import check_gravity_mps2
from forcegrasp.model.hand.constants import NUM_PARTS
from forcegrasp.model.hand.types import HandMesh


def _mujoco():
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - mujoco is part of the server install
        raise ImportError(
            "force labelling needs MuJoCo: pip install 'forcegrasp[server]' (mujoco>=3.2)"
        ) from exc
    return mujoco


@dataclass(frozen=True)
class PhysicsParams:
    """Contact and solver settings shared by every geom (the authors' values by default).

    Attributes:
        friction: (sliding, torsional, rolling) coefficients; with condim 3 only sliding acts.
        timeconst_s: solref[0], the contact time constant, seconds.
        dampratio: solref[1], the contact damping ratio: what the parameter search varies.
        solimp: MuJoCo impedance parameters (dmin, dmax, width m, midpoint, power).
        margin_m: contact margin of a hand-object pair, metres: contacts become active within this
            distance. It is set on the hand geoms only (the object's are 0), as the authors did: the
            pair's margin is then ``margin_m`` whether MuJoCo takes the larger of the two geoms'
            margins (before 3.5) or their sum (3.5 on).
        timestep_s: integration step, seconds.
        joint_damping: damping of the object's free joint (N s/m and N m s/rad).
        mass_kg: object mass, kilograms (1 kg for every object, the paper's normalisation).
        multiccd: MuJoCo's multi-contact convex collision flag.
    """

    friction: tuple[float, float, float] = (1.0, 0.5, 0.01)
    timeconst_s: float = 0.02
    dampratio: float = 1.0
    solimp: tuple[float, float, float, float, float] = (0.7, 0.95, 0.006, 0.5, 2.0)
    margin_m: float = 0.003
    timestep_s: float = 0.001
    joint_damping: float = 1.0
    mass_kg: float = 1.0
    multiccd: bool = True


def hold_test_params() -> PhysicsParams:
    """The settings of a hold test, as opposed to labelling: the evaluation's six-direction test
    (``evaluate.six_direction``) and the synthesizer's hold check (``optimize.hold_check``) both use
    them. Labelling's solimp, friction and step; solref "0.02 1" (MuJoCo's default, no per-grasp
    search); margin 0 (contacts only on touch); no damping on the object's free joint."""
    return PhysicsParams(margin_m=0.0, joint_damping=0.0, dampratio=1.0)


@dataclass
class Scene:
    """A compiled grasp scene.

    Attributes:
        model: the compiled ``mujoco.MjModel``.
        geom_part: geom id -> hand part id (0..15) for every hand geom.
        object_geoms: geom ids of the object's convex pieces.
        object_body: body id of the object.
        object_qpos_adr: address of the free joint in ``qpos`` (position (3,) then quaternion (4,)).
        object_qvel_adr: address of the free joint in ``qvel`` (linear (3,) then angular (3,)).
        skipped_parts: hand parts left out (too few vertices or a degenerate hull).
        object_radius_m: largest distance of an object vertex from the centre of mass, metres.
    """

    model: Any
    geom_part: dict[int, int]
    object_geoms: tuple[int, ...]
    object_body: int
    object_qpos_adr: int
    object_qvel_adr: int
    skipped_parts: tuple[int, ...] = ()
    object_radius_m: float = 0.0
    params: PhysicsParams = field(default_factory=PhysicsParams)


def convex_hull_mesh(points: np.ndarray, min_volume: float = 0.0) -> trimesh.Trimesh | None:
    """The convex hull of ``points (P, 3)`` as a mesh with outward winding, or None where qhull
    fails (flat or collinear points), the hull has fewer than 4 faces, or it encloses less than
    ``min_volume`` (cubic units of the points).

    The same vertices and faces as ``trimesh.convex.convex_hull`` gives on a hull that qhull
    orients consistently (qhull's ``QbB Pp Qt``, unreferenced points dropped in sorted order,
    zero-area faces dropped, each face turned to face away from the centroid), without the
    adjacency work of its consistency repair: that repair and ``Trimesh``'s processing took
    about 45 % of building a hold-test scene. The winding is then checked against qhull's own
    outward normals; a face that disagrees with them falls back to ``trimesh.convex.convex_hull``.
    """
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(points, qhull_options="QbB Pp Qt")
    except (QhullError, ValueError):
        return None
    vid = np.sort(hull.vertices)
    mask = np.zeros(len(hull.points), dtype=np.int64)
    mask[vid] = np.arange(len(vid))
    faces = mask[hull.simplices]
    vertices = hull.points[vid]
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    valid = norm > 1e-12 * max(1.0, float(norm.max(initial=0.0)))
    faces, tri, cross, norm, outward = (
        faces[valid], tri[valid], cross[valid], norm[valid], hull.equations[valid, :3]
    )  # fmt: skip
    if len(faces) < 4:
        return None
    area = 0.5 * norm
    centre = tri.mean(axis=1)
    centroid = (centre * area[:, None]).sum(0) / area.sum()
    backwards = ((cross / norm[:, None]) * (centre - centroid)).sum(1) < 0.0
    faces[backwards] = faces[backwards][:, ::-1]
    cross[backwards] *= -1.0
    if np.any((cross * outward).sum(1) <= 0.0):  # qhull's normals disagree: the careful path
        mesh = trimesh.convex.convex_hull(points)
        volume = abs(float(mesh.volume))
    else:
        mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False, validate=False)
        # qhull's own volume is that of the box-scaled points (QbB). Any vertex of a face gives
        # its plane's offset, so the face's first vertex before the flip serves.
        volume = abs(float(np.einsum("ij,ij->", tri[:, 0], cross))) / 6.0
    if len(mesh.faces) < 4 or volume < min_volume:
        return None
    return mesh


def hand_part_hulls(
    hand: HandMesh, min_vertices: int = 4, min_volume_m3: float = 1e-10
) -> tuple[dict[int, trimesh.Trimesh], tuple[int, ...]]:
    """Convex hull of each hand part's vertices.

    Args:
        hand: the posed hand, metres, vertices (V, 3), parts (V,) in [0, 16).
        min_vertices: a part with fewer vertices is skipped.
        min_volume_m3: a part whose hull is flatter than this (cubic metres) is skipped.

    Returns:
        ``({part id: hull mesh}, skipped part ids)``.
    """
    verts = np.asarray(hand.vertices, dtype=np.float64)
    parts = np.asarray(hand.parts, dtype=np.int64)
    if verts.ndim != 2 or verts.shape[1] != 3:
        raise ValueError(f"hand vertices must be (V, 3), got {verts.shape}")
    if parts.shape != (verts.shape[0],):
        raise ValueError(f"hand parts must be (V,) = ({verts.shape[0]},), got {parts.shape}")
    if not np.all(np.isfinite(verts)):
        raise ValueError("hand vertices contain NaN or inf")
    if parts.size and (parts.min() < 0 or parts.max() >= NUM_PARTS):
        raise ValueError(f"hand part ids must lie in [0, {NUM_PARTS})")
    hulls: dict[int, trimesh.Trimesh] = {}
    skipped: list[int] = []
    for k in range(NUM_PARTS):
        pts = verts[parts == k]
        if len(pts) < min_vertices:
            skipped.append(k)
            continue
        hull = convex_hull_mesh(pts, min_volume_m3)
        if hull is None:  # flat, collinear, or too thin
            skipped.append(k)
            continue
        hulls[k] = hull
    return hulls, tuple(skipped)


def object_mass_properties(
    mesh: trimesh.Trimesh, parts: list[trimesh.Trimesh], mass_kg: float
) -> np.ndarray:
    """Inertia tensor (3, 3), kg m^2, about the origin (the centre of mass) for ``mass_kg``.

    From the mesh itself when it is a closed volume, else from the union of its convex pieces
    (overlaps counted twice; pieces of a decomposition barely overlap).
    """
    if mesh.is_volume and mesh.volume > 0:
        inertia = np.asarray(mesh.moment_inertia, dtype=np.float64) / float(mesh.volume)
        return inertia * mass_kg
    total = 0.0
    acc = np.zeros((3, 3))
    for p in parts:
        vol = float(abs(p.volume))
        if vol <= 0:
            continue
        c = np.asarray(p.center_mass, dtype=np.float64)
        i_c = np.asarray(p.moment_inertia, dtype=np.float64)  # about its own centroid, density 1
        # Parallel-axis theorem to the origin (the object's centre of mass).
        acc += i_c + vol * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
        total += vol
    if total <= 0:
        raise ValueError("object has no volume: cannot compute its inertia")
    return acc / total * mass_kg


def _set_contact(geom, p: PhysicsParams, margin_m: float) -> None:
    geom.friction = np.asarray(p.friction, dtype=np.float64)
    geom.solref = np.array([p.timeconst_s, p.dampratio])
    geom.solimp = np.asarray(p.solimp, dtype=np.float64)
    geom.margin = margin_m


def add_object_pieces(spec: Any, body: Any, object_parts: list[trimesh.Trimesh], p: PhysicsParams):
    """Add the object's usable convex pieces (``usable_pieces``) to ``body`` of ``spec`` as mesh
    geoms ``object_piece_NNN`` with the contact settings of ``p`` and no margin, and massless (the
    body's explicit inertial carries the mass). Returns their names; raises ``ValueError`` when no
    piece has a volume."""
    mujoco = _mujoco()
    pieces = usable_pieces(object_parts)
    if not pieces:
        raise ValueError("object has no convex piece with a volume: cannot simulate it")
    names: list[str] = []
    for i, hull in enumerate(pieces):
        name = f"object_piece_{i:03d}"
        spec.add_mesh(
            name=name,
            uservert=np.asarray(hull.vertices, dtype=np.float64).ravel(),
            userface=np.asarray(hull.faces, dtype=np.int32).ravel(),
        )
        geom = body.add_geom()
        geom.name = name
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = name
        geom.mass = 0.0
        _set_contact(geom, p, 0.0)
        names.append(name)
    return names


def usable_pieces(
    parts: list[trimesh.Trimesh], min_volume_m3: float = 1e-12
) -> list[trimesh.Trimesh]:
    """The convex hulls of the decomposition's pieces, leaving out degenerate (flat) ones.

    MuJoCo collides every mesh geom as its convex hull anyway; passing the hull keeps its compiler
    from rejecting a nearly flat piece of a decomposition.
    """
    out = []
    for p in parts:
        v = np.asarray(p.vertices, dtype=np.float64)
        if len(v) < 4 or not np.all(np.isfinite(v)):
            continue
        hull = convex_hull_mesh(v, min_volume_m3)  # None: flat, collinear, or too thin
        if hull is not None:
            out.append(hull)
    return out


def _set_multiccd(mujoco, spec, on: bool) -> None:
    # MuJoCo 3.x has an opt-in enable flag; from MuJoCo 4 multi-CCD is on unless disabled.
    enable = getattr(mujoco.mjtEnableBit, "mjENBL_MULTICCD", None)
    disable = getattr(mujoco.mjtDisableBit, "mjDSBL_MULTICCD", None)
    if enable is not None:
        if on:
            spec.option.enableflags |= int(enable)
        else:
            spec.option.enableflags &= ~int(enable)
    if disable is not None:
        if on:
            spec.option.disableflags &= ~int(disable)
        else:
            spec.option.disableflags |= int(disable)


def build_scene(
    hand: HandMesh,
    object_mesh: trimesh.Trimesh,
    object_parts: list[trimesh.Trimesh],
    gravity_mps2: tuple[float, float, float] | np.ndarray = (0.0, 0.0, -9.81),
    params: PhysicsParams | None = None,
    allow_weak_gravity: bool = False,
) -> Scene:
    """Compile the MuJoCo scene of one grasp.

    Args:
        hand: posed hand in the object's canonical frame (metres).
        object_mesh: the object mesh, canonical frame (metres, centre of mass at the origin).
        object_parts: its convex decomposition (each piece treated as convex by MuJoCo).
        gravity_mps2: (3,) the acceleration, m/s^2 (under 2 m/s^2 only with ``allow_weak_gravity``).
        params: physics settings; the authors' by default.

    Returns:
        The compiled ``Scene``.
    """
    mujoco = _mujoco()
    p = params or PhysicsParams()
    g = np.asarray(gravity_mps2, dtype=np.float64).reshape(-1)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ValueError(f"gravity_mps2 must be 3 finite numbers (m/s^2), got {gravity_mps2!r}")
    check_gravity_mps2(g, allow_weak=allow_weak_gravity)
    if not object_parts:
        raise ValueError("object has no convex pieces")

    hulls, skipped = hand_part_hulls(hand)

    spec = mujoco.MjSpec()
    spec.modelname = "grasp"
    spec.option.timestep = p.timestep_s
    spec.option.gravity = g
    _set_multiccd(mujoco, spec, p.multiccd)

    hand_names: dict[str, int] = {}
    for k, hull in hulls.items():
        name = f"hand_part_{k:02d}"
        spec.add_mesh(
            name=name,
            uservert=np.asarray(hull.vertices, dtype=np.float64).ravel(),
            userface=np.asarray(hull.faces, dtype=np.int32).ravel(),
        )
        geom = spec.worldbody.add_geom()
        geom.name = name
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = name
        geom.rgba = np.array([0.9, 0.7, 0.6, 1.0])
        _set_contact(geom, p, p.margin_m)
        hand_names[name] = k

    body = spec.worldbody.add_body()
    body.name = "object"
    body.explicitinertial = True
    body.mass = p.mass_kg
    body.ipos = np.zeros(3)  # the canonical frame puts the centre of mass at the origin
    inertia = object_mass_properties(object_mesh, object_parts, p.mass_kg)
    # MuJoCo's fullinertia order: ixx, iyy, izz, ixy, ixz, iyz.
    body.fullinertia = np.array(
        [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    )
    joint = body.add_freejoint()
    joint.name = "object_free"
    try:  # MuJoCo 4 takes (linear, polynomial terms...); MuJoCo 3 a scalar
        joint.damping = np.array([p.joint_damping, 0.0, 0.0])
    except TypeError:
        joint.damping = p.joint_damping
    object_names = add_object_pieces(spec, body, object_parts, p)
    for name in object_names:
        spec.geom(name).rgba = np.array([0.3, 0.5, 0.9, 1.0])

    try:
        model = spec.compile()
    except Exception as exc:
        raise ValueError(f"MuJoCo could not compile the grasp scene: {exc}") from exc

    geom_part = {
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n): k for n, k in hand_names.items()
    }
    object_geoms = tuple(
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in object_names
    )
    body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    jnt_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "object_free")
    return Scene(
        model=model,
        geom_part=geom_part,
        object_geoms=object_geoms,
        object_body=body_id,
        object_qpos_adr=int(model.jnt_qposadr[jnt_id]),
        object_qvel_adr=int(model.jnt_dofadr[jnt_id]),
        skipped_parts=skipped,
        object_radius_m=float(np.linalg.norm(object_mesh.vertices, axis=1).max()),
        params=p,
    )
