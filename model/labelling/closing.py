"""A hand that closes in MuJoCo: the 16 part hulls jointed as the hand's kinematic tree.

``build_closing_scene(rig, object_mesh, object_parts)`` compiles a scene in which the palm (part 0)
is fixed in the world and each finger part is a body of a chain, jointed to its parent by one
hinge through the joint's posed position, about the joint's flexion axis. The object is fixed in
place by default (``object_free=False``); with ``object_free`` it is a free 1 kg body without
gravity that the fingers may push. ``close_fingers(scene, params)`` then drives every hinge closed
under position control (the targets move towards the flexion limit at ``speed_rad_s``, the
actuator torque is bounded by ``max_torque_nm``) and holds a joint where it is once

- a part of its finger beyond it (the part it moves) is ``target_depth_m`` deep in the object
  (MuJoCo's contact distance of the hull against the object's convex pieces), or the contact
  normal force on such a part reaches ``target_force_n``;
- or the joint stalls: its target is ``stall_lag_rad`` ahead of it (the bounded actuator cannot
  push further) or it reached its limit.

A stopped joint is locked (its angle held exactly), and no joint opens below its range's lower
end (the grasp's own pose): MuJoCo's joint limits are soft, and a part that starts deep in the
object would otherwise be pushed back out, losing the squeeze the grasp had.

The hinge angles at the end are what a caller turns back into a hand pose (the angle of hinge j
is a rotation about the rest-frame flexion axis composed after joint j's own rotation; see
:class:`HandRig`).

Contact settings are the hold test's (``scene.hold_test_params``: the same hulls, friction and
solver settings as the evaluation's six-direction test), so a depth measured here is the depth the
hold test will see. Hand parts do not collide with each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcegrasp.model.hand.constants import NUM_JOINTS, NUM_PARTS, PARENTS
from forcegrasp.model.hand.types import HandMesh
from forcegrasp.model.labelling.scene import (
    PhysicsParams,
    _mujoco,
    _set_contact,
    _set_multiccd,
    add_object_pieces,
    hand_part_hulls,
    hold_test_params,
    object_mass_properties,
)

# Collision bits: hand geoms collide with the object only, never with each other.
_HAND_TYPE, _OBJECT_TYPE = 1, 2


@dataclass(frozen=True)
class HandRig:
    """One posed hand as a jointed tree (metres, radians; the object's canonical frame).

    Attributes:
        vertices: (V, 3) posed hand vertices; parts (V,) their part ids in [0, 16).
        joint_pos: (16, 3) posed joint positions (MANO order).
        joint_rot: (16, 3, 3) world rotation of each joint (rest frame -> posed), what the
            hand's forward kinematics gives: a point ``x`` rigidly carried by joint j is at
            ``joint_rot[j] @ (x_rest - J_rest[j]) + joint_pos[j]``.
        hinge_axis: (16, 3) unit flexion axis of each joint in the rest frame (row 0 unused):
            hinge j at angle q turns joint j's relative rotation ``R_j`` into ``R_j Rot(axis, q)``.
        hinge_range: (16, 2) lower and upper hinge angle, radians (row 0 unused).
    """

    vertices: np.ndarray
    parts: np.ndarray
    joint_pos: np.ndarray
    joint_rot: np.ndarray
    hinge_axis: np.ndarray
    hinge_range: np.ndarray

    def mesh(self) -> HandMesh:
        """The rig's hand as a ``HandMesh`` for the part hulls (faces unused: empty)."""
        empty = np.zeros((0, 3), dtype=np.int64)
        return HandMesh(
            vertices=np.asarray(self.vertices, dtype=np.float64),
            faces=empty,
            faces_sealed=empty,
            parts=np.asarray(self.parts, dtype=np.int64),
            joints=np.asarray(self.joint_pos, dtype=np.float64),
        )


@dataclass(frozen=True)
class ClosingParams:
    """How the fingers close (see the module docstring).

    Attributes:
        target_depth_m: a joint stops once a part it moves is this deep in the object, metres.
        target_force_n: or once the contact normal force on such a part reaches this, newtons.
        cap_depth_m: None: a joint stops when any part it moves reaches ``target_depth_m``. Else
            it stops when its own part reaches ``target_depth_m`` or any part it moves reaches
            this cap (a finger whose tip touches first may then still wrap its other phalanges).
        speed_rad_s: speed of the position targets towards the flexion limit.
        kp_nm_per_rad: position gain of each hinge actuator.
        damping_nms: joint damping (N m s / rad); armature_kgm2: rotor inertia added per hinge.
        max_torque_nm: (proximal, middle, distal) bound on the actuator torque, N m.
        stall_lag_rad: a joint whose target runs this far ahead of it has stalled.
        max_time_s: simulated time at most.
        check_every: steps between the stop checks.
        part_mass_kg: mass of each finger part (a small sphere's inertia about its centre).
        object_free: the object is a free body (no gravity) instead of fixed in place.
        object_damping: damping of the free object's joint (N s/m and N m s/rad).
        settle_s: with a free object, simulated time after every joint stopped (the hand
            locked) for the object to come to rest.
    """

    target_depth_m: float = 0.003
    target_force_n: float = float("inf")
    cap_depth_m: float | None = None
    speed_rad_s: float = 2.0
    kp_nm_per_rad: float = 2.0
    damping_nms: float = 0.05
    armature_kgm2: float = 1e-4
    max_torque_nm: tuple[float, float, float] = (0.6, 0.4, 0.25)
    stall_lag_rad: float = 0.15
    max_time_s: float = 1.5
    check_every: int = 2
    part_mass_kg: float = 0.02
    object_free: bool = False
    object_damping: float = 20.0
    settle_s: float = 0.2


@dataclass
class ClosingScene:
    """A compiled closing scene.

    Attributes:
        model: ``mujoco.MjModel``.
        geom_part: geom id -> hand part id for every hand geom.
        object_geoms: the object's geom ids.
        body: (16,) body id of each finger part (-1 for the palm, which is the world body, and
            left-out parts).
        hinge_qpos: (16,) qpos address of each joint's hinge (-1 for the wrist, or a part left
            out with all its descendants).
        hinge_dof: (16,) dof address of each hinge (-1 likewise).
        actuator: (16,) actuator id of each hinge (-1 likewise).
        subtree: per joint, the parts its hinge moves (itself and its finger's further parts).
        skipped_parts: parts left out (degenerate hulls; a finger beyond one is left out too).
        object_qpos_adr: the object's free joint in qpos when ``object_free`` (else -1).
    """

    model: Any
    geom_part: dict[int, int]
    object_geoms: tuple[int, ...]
    body: np.ndarray
    hinge_qpos: np.ndarray
    hinge_dof: np.ndarray
    actuator: np.ndarray
    subtree: tuple[tuple[int, ...], ...]
    skipped_parts: tuple[int, ...] = ()
    object_qpos_adr: int = -1
    params: PhysicsParams = field(default_factory=hold_test_params)


@dataclass(frozen=True)
class ClosingResult:
    """What :func:`close_fingers` did.

    Attributes:
        angles: (16,) final hinge angles, radians (0 for the wrist and left-out parts).
        stop: (16,) why each joint stopped: ``depth``, ``force``, ``stall``, ``limit``, ``time``
            (``-`` for the wrist and left-out parts).
        part_depth_m: (16,) deepest contact of each part at the end, metres (0: no contact).
        part_force_n: (16,) contact normal force on each part at the end, newtons.
        time_s: simulated seconds.
        object_pos: (3,) the object's final position (zeros when it is fixed).
        object_quat: (4,) its final orientation (w, x, y, z).
    """

    angles: np.ndarray
    stop: tuple[str, ...]
    part_depth_m: np.ndarray
    part_force_n: np.ndarray
    time_s: float
    object_pos: np.ndarray
    object_quat: np.ndarray


def _mat_to_quat(mujoco: Any, r: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r, dtype=np.float64).reshape(9))
    return q


def _subtrees() -> list[list[int]]:
    """Per joint, the joints below it (itself included)."""
    out: list[list[int]] = [[j] for j in range(NUM_JOINTS)]
    for j in range(NUM_JOINTS - 1, 0, -1):
        p = PARENTS[j]
        if p >= 0:
            out[p].extend(out[j])
    return out


def build_closing_scene(
    rig: HandRig,
    object_mesh: Any,
    object_parts: list[Any],
    closing: ClosingParams | None = None,
    params: PhysicsParams | None = None,
) -> ClosingScene:
    """Compile the closing scene of one hand and one object (see the module docstring).

    Args:
        rig: the posed hand as a jointed tree.
        object_mesh: the object (canonical frame, metres, centre of mass at the origin).
        object_parts: its convex pieces.
        closing: the closing settings (for the actuators and the object's freedom).
        params: contact settings (the hold test's by default).
    """
    mujoco = _mujoco()
    c = closing or ClosingParams()
    p = params or hold_test_params()
    hulls, skipped = hand_part_hulls(rig.mesh())
    # A finger part beyond a left-out part has no body to hang on: leave it out too.
    present = set(hulls)
    for j in range(1, NUM_JOINTS):
        if PARENTS[j] > 0 and PARENTS[j] not in present:
            present.discard(j)
    pos = np.asarray(rig.joint_pos, dtype=np.float64)
    rot = np.asarray(rig.joint_rot, dtype=np.float64)
    axis = np.asarray(rig.hinge_axis, dtype=np.float64)
    rng = np.asarray(rig.hinge_range, dtype=np.float64)

    spec = mujoco.MjSpec()
    spec.modelname = "closing"
    spec.compiler.degree = False  # hinge ranges in radians
    spec.option.timestep = p.timestep_s
    spec.option.gravity = np.zeros(3)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    _set_multiccd(mujoco, spec, p.multiccd)

    def add_hull(body: Any, k: int, verts: np.ndarray) -> str:
        name = f"hand_part_{k:02d}"
        spec.add_mesh(
            name=name,
            uservert=np.ascontiguousarray(verts, dtype=np.float64).ravel(),
            userface=np.asarray(hulls[k].faces, dtype=np.int32).ravel(),
        )
        g = body.add_geom()
        g.name = name
        g.type = mujoco.mjtGeom.mjGEOM_MESH
        g.meshname = name
        g.contype, g.conaffinity = _HAND_TYPE, _OBJECT_TYPE
        g.mass = 0.0
        _set_contact(g, p, p.margin_m)
        return name

    hand_names: dict[str, int] = {}
    if 0 in hulls:
        hand_names[add_hull(spec.worldbody, 0, hulls[0].vertices)] = 0
    bodies: dict[int, Any] = {0: spec.worldbody}
    torque = {1: c.max_torque_nm[0], 2: c.max_torque_nm[1], 3: c.max_torque_nm[2]}
    depth_in_finger = {j: 1 + (j - 1) % 3 for j in range(1, NUM_JOINTS)}
    for j in range(1, NUM_JOINTS):
        if j not in present:
            continue
        parent = PARENTS[j]
        if parent == 0:
            p_rot, p_pos = np.eye(3), np.zeros(3)
        else:
            p_rot, p_pos = rot[parent], pos[parent]
        body = bodies[parent].add_body()
        body.name = f"part_{j:02d}"
        body.pos = p_rot.T @ (pos[j] - p_pos)
        body.quat = _mat_to_quat(mujoco, p_rot.T @ rot[j])
        body.explicitinertial = True
        body.mass = c.part_mass_kg
        body.ipos = rot[j].T @ (np.asarray(hulls[j].vertices).mean(0) - pos[j])
        i_diag = 0.4 * c.part_mass_kg * 0.008**2
        body.inertia = np.array([i_diag, i_diag, i_diag])
        lo, hi = float(rng[j, 0]), float(rng[j, 1])
        if hi > lo:  # an empty range: the part is carried rigidly by its parent
            jnt = body.add_joint()
            jnt.name = f"hinge_{j:02d}"
            jnt.type = mujoco.mjtJoint.mjJNT_HINGE
            jnt.axis = axis[j] / np.linalg.norm(axis[j])
            jnt.pos = np.zeros(3)
            jnt.range = np.array([lo, hi])
            jnt.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            try:  # MuJoCo 4 takes (linear, polynomial terms...); MuJoCo 3 a scalar
                jnt.damping = np.array([c.damping_nms, 0.0, 0.0])
            except TypeError:
                jnt.damping = c.damping_nms
            jnt.armature = c.armature_kgm2
            act = spec.add_actuator()
            act.name = f"close_{j:02d}"
            act.target = jnt.name
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.set_to_position(kp=c.kp_nm_per_rad)
            act.ctrlrange = np.array([lo, hi])
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            tau = torque[depth_in_finger[j]]
            act.forcerange = np.array([-tau, tau])
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        local = rot[j].T @ (np.asarray(hulls[j].vertices, dtype=np.float64) - pos[j]).T
        hand_names[add_hull(body, j, local.T)] = j
        bodies[j] = body

    obj_body = spec.worldbody.add_body()
    obj_body.name = "object"
    obj_body.explicitinertial = True
    obj_body.mass = p.mass_kg
    obj_body.ipos = np.zeros(3)
    inertia = object_mass_properties(object_mesh, object_parts, p.mass_kg)
    obj_body.fullinertia = np.array(
        [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    )
    if c.object_free:
        fj = obj_body.add_freejoint()
        fj.name = "object_free"
        try:
            fj.damping = np.array([c.object_damping, 0.0, 0.0])
        except TypeError:
            fj.damping = c.object_damping
    object_names = add_object_pieces(spec, obj_body, object_parts, p)
    for name in object_names:
        g = spec.geom(name)
        g.contype, g.conaffinity = _OBJECT_TYPE, _HAND_TYPE

    try:
        model = spec.compile()
    except Exception as exc:
        raise ValueError(f"MuJoCo could not compile the closing scene: {exc}") from exc

    def gid(n: str) -> int:
        return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n))

    hinge_qpos = np.full(NUM_JOINTS, -1, dtype=np.int64)
    hinge_dof = np.full(NUM_JOINTS, -1, dtype=np.int64)
    actuator = np.full(NUM_JOINTS, -1, dtype=np.int64)
    body_ids = np.full(NUM_JOINTS, -1, dtype=np.int64)
    for j in range(1, NUM_JOINTS):
        if j not in present:
            continue
        body_ids[j] = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"part_{j:02d}"))
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"hinge_{j:02d}")
        if jid < 0:
            continue
        hinge_qpos[j] = int(model.jnt_qposadr[jid])
        hinge_dof[j] = int(model.jnt_dofadr[jid])
        actuator[j] = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"close_{j:02d}"))
    obj_adr = -1
    if c.object_free:
        fid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "object_free")
        obj_adr = int(model.jnt_qposadr[fid])
    subtree = tuple(tuple(k for k in s if k in present) for s in _subtrees())
    return ClosingScene(
        model=model,
        geom_part={gid(n): k for n, k in hand_names.items()},
        object_geoms=tuple(gid(n) for n in object_names),
        body=body_ids,
        hinge_qpos=hinge_qpos,
        hinge_dof=hinge_dof,
        actuator=actuator,
        subtree=subtree,
        skipped_parts=tuple(sorted(set(range(NUM_PARTS)) - present - {0} | set(skipped))),
        object_qpos_adr=obj_adr,
        params=p,
    )


def part_contacts(scene: ClosingScene, data: Any) -> tuple[np.ndarray, np.ndarray]:
    """(16,) deepest penetration (metres, >= 0) and (16,) summed contact normal force (newtons)
    of each hand part against the object, from ``data``'s current contacts."""
    mujoco = _mujoco()
    depth = np.zeros(NUM_PARTS)
    force = np.zeros(NUM_PARTS)
    f6 = np.zeros(6)
    for i in range(data.ncon):
        con = data.contact[i]
        k = scene.geom_part.get(int(con.geom1), scene.geom_part.get(int(con.geom2)))
        if k is None:
            continue
        depth[k] = max(depth[k], -float(con.dist))
        mujoco.mj_contactForce(scene.model, data, i, f6)
        force[k] += abs(float(f6[0]))
    return depth, force


def close_fingers(scene: ClosingScene, closing: ClosingParams | None = None) -> ClosingResult:
    """Drive every hinge closed under position control until it stops (module docstring).

    Deterministic: the same scene and settings give the same angles.
    """
    mujoco = _mujoco()
    c = closing or ClosingParams()
    m = scene.model
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    joints = [j for j in range(1, NUM_JOINTS) if scene.hinge_qpos[j] >= 0]
    qa = scene.hinge_qpos
    act = scene.actuator
    dof = scene.hinge_dof
    lo = {j: float(m.jnt_range[m.dof_jntid[dof[j]], 0]) for j in joints}
    hi = {j: float(m.jnt_range[m.dof_jntid[dof[j]], 1]) for j in joints}
    stop = {j: "" for j in joints}
    target = {j: float(data.qpos[qa[j]]) for j in joints}
    dt = float(m.opt.timestep)
    step_rad = c.speed_rad_s * dt * c.check_every
    n_checks = int(np.ceil(c.max_time_s / (dt * c.check_every)))
    depth, force = part_contacts(scene, data)
    t = 0
    for _ in range(n_checks + 1):
        for j in joints:
            if stop[j]:
                continue
            q = float(data.qpos[qa[j]])
            sub = list(scene.subtree[j])
            if c.cap_depth_m is None:
                deep = depth[sub].max() >= c.target_depth_m
            else:  # its own part at the target, or a part it moves at the cap
                deep = depth[j] >= c.target_depth_m or depth[sub].max() >= c.cap_depth_m
            if deep:
                stop[j] = "depth"
            elif force[sub].max() >= c.target_force_n:
                stop[j] = "force"
            elif target[j] - q > c.stall_lag_rad:
                stop[j] = "stall"
            elif q >= hi[j] - 1e-3:
                stop[j] = "limit"
            if stop[j]:
                target[j] = q  # hold it where it is
            else:
                target[j] = min(target[j] + step_rad, hi[j])
            data.ctrl[act[j]] = target[j]
        if all(stop.values()) or t >= n_checks:
            break
        mujoco.mj_step(m, data, nstep=c.check_every)
        t += 1
        if not np.all(np.isfinite(data.qpos)):
            raise FloatingPointError("non-finite state while closing the hand")
        # A stopped joint is locked where it stopped, and no joint opens past the grasp's own
        # pose: the contacts of a part already deep in the object would push it out, and
        # MuJoCo's joint limits are soft.
        for j in joints:
            q = float(data.qpos[qa[j]])
            if stop[j] or q < lo[j]:
                data.qpos[qa[j]] = target[j] if stop[j] else lo[j]
                data.qvel[dof[j]] = 0.0
        mujoco.mj_forward(m, data)
        depth, force = part_contacts(scene, data)
    for j in joints:
        if not stop[j]:
            stop[j] = "time"
            target[j] = float(data.qpos[qa[j]])
    if scene.object_qpos_adr >= 0 and c.settle_s > 0:  # the hand locked, the object settles
        for _ in range(int(np.ceil(c.settle_s / (dt * c.check_every)))):
            for j in joints:
                data.ctrl[act[j]] = target[j]
            mujoco.mj_step(m, data, nstep=c.check_every)
            for j in joints:
                data.qpos[qa[j]] = target[j]
                data.qvel[dof[j]] = 0.0
        mujoco.mj_forward(m, data)
        if not np.all(np.isfinite(data.qpos)):
            raise FloatingPointError("non-finite state while the object settled")
        depth, force = part_contacts(scene, data)
    angles = np.zeros(NUM_JOINTS)
    for j in joints:
        angles[j] = float(data.qpos[qa[j]])
    if scene.object_qpos_adr >= 0:
        a = scene.object_qpos_adr
        opos, oquat = data.qpos[a : a + 3].copy(), data.qpos[a + 3 : a + 7].copy()
    else:
        opos, oquat = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    return ClosingResult(
        angles=angles,
        stop=tuple(stop.get(j, "-") for j in range(NUM_JOINTS)),
        part_depth_m=depth,
        part_force_n=force,
        time_s=t * c.check_every * dt,
        object_pos=opos,
        object_quat=oquat,
    )


@dataclass(frozen=True)
class Balance:
    """The contact forces on the object of a hold scene at its first state (before any step).

    Attributes:
        net_force_n: (3,) sum of the contact forces on the object, newtons (world frame).
        total_normal_n: sum of the contacts' normal forces, newtons.
        parts: hand parts in contact.
    """

    net_force_n: np.ndarray
    total_normal_n: float
    parts: int

    @property
    def imbalance(self) -> float:
        """|net force| / total normal force (0: the squeeze cancels; 1: it all pushes one way,
        or nothing touches)."""
        if self.total_normal_n <= 1e-9:
            return 1.0
        return float(np.linalg.norm(self.net_force_n) / self.total_normal_n)


def initial_balance(scene: Any) -> Balance:
    """:class:`Balance` of a ``labelling.scene.Scene`` (the static hand, the object free) at its
    initial state: how far the hand's squeeze pushes the object one way. The constraint forces
    answer the scene's gravity too (friction carrying the weight): build the scene with zero
    gravity (``allow_weak_gravity=True``) to see the squeeze alone."""
    mujoco = _mujoco()
    data = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, data)
    net = np.zeros(3)
    total = 0.0
    parts: set[int] = set()
    f6 = np.zeros(6)
    objects = set(scene.object_geoms)
    for i in range(data.ncon):
        con = data.contact[i]
        mujoco.mj_contactForce(scene.model, data, i, f6)
        # The force in the contact frame (rows: normal, tangents) acts on geom2, minus on geom1.
        fw = con.frame.reshape(3, 3).T @ f6[:3]
        net += fw if int(con.geom2) in objects else -fw
        total += abs(float(f6[0]))
        k = scene.geom_part.get(int(con.geom1), scene.geom_part.get(int(con.geom2)))
        if k is not None:
            parts.add(k)
    return Balance(net_force_n=net, total_normal_n=total, parts=len(parts))


def part_poses(scene: ClosingScene, angles: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """World (rotation (3, 3), position (3,)) of every hand part's body at hinge ``angles`` (16,)
    (the palm at the identity): for checking a pose taken back from the scene."""
    mujoco = _mujoco()
    data = mujoco.MjData(scene.model)
    for j in range(1, NUM_JOINTS):
        if scene.hinge_qpos[j] >= 0:
            data.qpos[scene.hinge_qpos[j]] = float(angles[j])
    mujoco.mj_kinematics(scene.model, data)
    out = {0: (np.eye(3), np.zeros(3))}
    for j in range(1, NUM_JOINTS):
        bid = int(scene.body[j])
        if bid < 0:
            continue
        out[j] = (data.xmat[bid].reshape(3, 3).copy(), data.xpos[bid].copy())
    return out


__all__ = [
    "Balance",
    "ClosingParams",
    "ClosingResult",
    "ClosingScene",
    "HandRig",
    "build_closing_scene",
    "close_fingers",
    "initial_balance",
    "part_contacts",
    "part_poses",
]
