"""The closing stage: a grasp's fingers driven closed in MuJoCo, the final angles taken back as a
MANO-format pose.

``close_hand(params, obj, layer, config)`` takes a batch of hands (global orientation, full
finger pose, translation, optional betas; the object's canonical frame), builds for each the
jointed hand of :mod:`forcegrasp.model.labelling.closing` (palm fixed, one flexion hinge per finger
joint about the joint's anatomical flexion axis, ``layer.joint_frames[:, :, 0]``), closes its
fingers under bounded position control until a part is ``target_depth_m`` deep in the object (or
a contact force target, a stall or the flexion limit), and composes each hinge angle ``q_j`` with
the joint's own rotation: ``R_j' = R_j Rot(a_j, q_j)``. The result is a pose of the same layer:
``layer(hand_pose=...)`` puts every joint where MuJoCo's part bodies are.

Deterministic (MuJoCo's stepping is); about 0.1-0.5 s per hand on one core.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch

from forcegrasp.model.hand.constants import NUM_JOINTS, PARENTS
from forcegrasp.model.hand.lbs import blend_shapes, forward_kinematics
from forcegrasp.model.hand.limits import local_limits
from forcegrasp.model.hand.rotations import axis_angle_to_matrix, matrix_to_axis_angle


@dataclass(frozen=True)
class ClosingConfig:
    """Settings of :func:`close_hand`.

    Attributes:
        target_depth_m: a joint stops once a part it moves is this deep in the object (MuJoCo's
            contact distance of the part hull), metres. The distinction test allows 5 mm.
        target_force_n: or once the contact normal force on such a part reaches this (newtons;
            inf: depth only. The light finger bodies of the closing scene press deeper per newton
            than the static hand of a hold test, so depth is the reliable stop).
        cap_depth_m: None: a joint stops when any part it moves is at the target depth; else
            when its own part is, or any part it moves is at this cap (the fingers wrap on).
        max_close_rad: no hinge closes more than this past the grasp's own flexion.
        speed_rad_s, max_torque_nm, stall_lag_rad, max_time_s, armature_kgm2: see
            ``labelling.closing.ClosingParams``. The armature sets how heavy a finger is at its
            contacts (0.002 kg m^2 is about 1 kg at 4 cm, the object's mass: a contact force
            then means about what it means in the hold test, where the hand is static).
        object_free: the object may move while the fingers close (it is fixed by default); the
            hand is then carried into the object's final frame.
        object_damping, settle_s: the free object's damping and its settling time after the
            fingers stopped (see ``labelling.closing.ClosingParams``).
        fingers: which fingers close (the others keep their pose). The thumb is left out by
            default: its flexion hinges sweep it across the palm, away from the opposition the
            grasp had (measured: pad opposition 73 % -> 44 % of 96 grasps when it closed too).
    """

    target_depth_m: float = 0.003
    target_force_n: float = float("inf")
    cap_depth_m: float | None = None
    max_close_rad: float = 1.2
    speed_rad_s: float = 2.0
    max_torque_nm: tuple[float, float, float] = (0.6, 0.4, 0.25)
    stall_lag_rad: float = 0.15
    max_time_s: float = 1.5
    armature_kgm2: float = 1e-4
    object_free: bool = False
    object_damping: float = 20.0
    settle_s: float = 0.2
    fingers: tuple[str, ...] = ("index", "middle", "ring", "pinky")

    def with_(self, **kw: object) -> ClosingConfig:
        return replace(self, **kw)  # type: ignore[arg-type]

    def physics(self) -> Any:
        from forcegrasp.model.labelling.closing import ClosingParams

        return ClosingParams(
            target_depth_m=self.target_depth_m,
            target_force_n=self.target_force_n,
            cap_depth_m=self.cap_depth_m,
            speed_rad_s=self.speed_rad_s,
            max_torque_nm=self.max_torque_nm,
            stall_lag_rad=self.stall_lag_rad,
            max_time_s=self.max_time_s,
            armature_kgm2=self.armature_kgm2,
            object_free=self.object_free,
            object_damping=self.object_damping,
            settle_s=self.settle_s,
        )


@dataclass
class ClosedHands:
    """What :func:`close_hand` returns.

    Attributes:
        global_orient (B, 3), hand_pose (B, 45) full pose, transl (B, 3), betas (B, K): the closed
            hands (``hand_pose`` in the same convention as given: the full axis-angle pose).
        angles: (B, 16) hinge angles applied, radians.
        stops: per hand, why each joint stopped (``labelling.closing.ClosingResult.stop``).
        part_depth_m, part_force_n: (B, 16) the closing scene's contacts at the end.
        seconds: (B,) wall-clock seconds per hand.
        failed: per hand, why its closing failed (None: closed; a failed hand is returned as given).
    """

    global_orient: torch.Tensor
    hand_pose: torch.Tensor
    transl: torch.Tensor
    betas: torch.Tensor
    angles: np.ndarray
    stops: list[tuple[str, ...]]
    part_depth_m: np.ndarray
    part_force_n: np.ndarray
    seconds: np.ndarray
    failed: list[str | None] = field(default_factory=list)

    def params(self) -> dict[str, torch.Tensor]:
        return {
            "global_orient": self.global_orient,
            "hand_pose": self.hand_pose,
            "transl": self.transl,
            "betas": self.betas,
        }


_FINGER_OF = {
    **{j: "index" for j in (1, 2, 3)},
    **{j: "middle" for j in (4, 5, 6)},
    **{j: "pinky" for j in (7, 8, 9)},
    **{j: "ring" for j in (10, 11, 12)},
    **{j: "thumb" for j in (13, 14, 15)},
}


def joint_transforms(
    layer: Any,
    global_orient: torch.Tensor,
    full_pose: torch.Tensor,
    betas: torch.Tensor,
    transl: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Posed joint positions (B, 16, 3) metres and world rotations (B, 16, 3, 3) of the layer's
    forward kinematics (the same as its LBS uses) for (B, 3), (B, 45), (B, K), (B, 3)."""
    b = global_orient.shape[0]
    joints = layer.j_template[None] + blend_shapes(betas, layer.j_shapedirs)
    rots = axis_angle_to_matrix(torch.cat([global_orient, full_pose], 1).reshape(b, -1, 3))
    posed, rot_world, _ = forward_kinematics(rots, joints, tuple(PARENTS))
    return posed + transl[:, None, :], rot_world


def hinge_ranges(layer: Any, full_pose: np.ndarray, cfg: ClosingConfig) -> np.ndarray:
    """(16, 2) hinge ranges for one hand: from 0 up to the anatomical flexion limit less the
    joint's present flexion (at most ``max_close_rad``); an empty range (fingers not in
    ``cfg.fingers``, joints at their limit) locks the joint."""
    frames = layer.joint_frames.detach().double().cpu().numpy()
    _, upper = local_limits()
    r = np.asarray(full_pose, dtype=np.float64).reshape(NUM_JOINTS - 1, 3)
    out = np.zeros((NUM_JOINTS, 2))
    for j in range(1, NUM_JOINTS):
        flex = float(frames[j][:, 0] @ r[j - 1])  # the anatomical flexion component
        room = min(cfg.max_close_rad, max(0.0, float(upper[j, 0]) - flex))
        if _FINGER_OF[j] not in cfg.fingers:
            room = 0.0
        out[j] = (0.0, room)
    return out


def apply_hinges(
    layer: Any, full_pose: torch.Tensor, angles: np.ndarray | torch.Tensor
) -> torch.Tensor:
    """(B, 45) full pose with each joint's relative rotation composed with its flexion hinge:
    ``R_j' = R_j Rot(a_j, angles[:, j])`` (``angles`` (B, 16), column 0 ignored)."""
    b = full_pose.shape[0]
    a = torch.as_tensor(np.asarray(angles), dtype=full_pose.dtype).reshape(b, NUM_JOINTS)[:, 1:]
    axes = layer.joint_frames[1:, :, 0].to(full_pose.dtype)  # (15, 3)
    axes = axes / axes.norm(dim=-1, keepdim=True)
    r = axis_angle_to_matrix(full_pose.reshape(b, NUM_JOINTS - 1, 3))
    hinge = axis_angle_to_matrix(axes[None] * a[..., None])
    return matrix_to_axis_angle(r @ hinge).reshape(b, -1)


def _object_inverse(pos: np.ndarray, quat_wxyz: np.ndarray) -> np.ndarray:
    """(4, 4) the inverse of the object's rigid pose (position (3,), quaternion w, x, y, z)."""
    w, x, y, z = (float(v) for v in quat_wxyz / np.linalg.norm(quat_wxyz))
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    t = np.eye(4)
    t[:3, :3] = r.T
    t[:3, 3] = -r.T @ np.asarray(pos, dtype=np.float64)
    return t


def close_hand(
    params: dict[str, torch.Tensor],
    obj: Any,
    layer: Any,
    config: ClosingConfig | None = None,
) -> ClosedHands:
    """Close the fingers of a batch of hands on ``obj`` in MuJoCo (module docstring).

    Args:
        params: ``global_orient`` (B, 3), ``hand_pose`` (B, 45) the full axis-angle finger pose
            (no PCA, no mean offset: ``layer.full_hand_pose``'s output), ``transl`` (B, 3) metres,
            optional ``betas`` (B, K); in ``obj``'s canonical frame.
        obj: a ``GraspObject`` (``.mesh``, ``.convex_parts()``).
        layer: the hand layer the parameters belong to (full pose, not PCA).
        config: :class:`ClosingConfig`.

    Returns:
        :class:`ClosedHands`; a hand whose scene cannot be built or simulated comes back unchanged
        with the reason in ``failed``.
    """
    from forcegrasp.model.labelling.closing import HandRig, build_closing_scene, close_fingers

    if getattr(layer, "use_pca", False):
        raise ValueError("close_hand needs a hand layer with the full 45-D pose (use_pca=False)")
    cfg = config or ClosingConfig()
    go = torch.as_tensor(params["global_orient"]).float().reshape(-1, 3)
    pose = torch.as_tensor(params["hand_pose"]).float().reshape(go.shape[0], -1)
    tr = torch.as_tensor(params["transl"]).float().reshape(-1, 3)
    b = go.shape[0]
    betas = params.get("betas")
    be = (
        torch.zeros(b, layer.num_betas)
        if betas is None
        else torch.as_tensor(betas).float().reshape(b, -1)
    )
    with torch.no_grad():
        out = layer.posed(go, pose, be, tr)
        jpos, jrot = joint_transforms(layer, go, pose, be, tr)
    parts_np = out.parts.cpu().numpy().astype(np.int64)
    axes = layer.joint_frames[:, :, 0].detach().double().cpu().numpy()
    obj_parts = [p for p in obj.convex_parts() if len(p.vertices) >= 4]
    phys = cfg.physics()
    angles = np.zeros((b, NUM_JOINTS))
    stops: list[tuple[str, ...]] = []
    depth = np.zeros((b, NUM_JOINTS))
    force = np.zeros((b, NUM_JOINTS))
    secs = np.zeros(b)
    failed: list[str | None] = []
    moved = np.repeat(np.eye(4)[None], b, axis=0)
    for i in range(b):
        t0 = time.perf_counter()
        rig = HandRig(
            vertices=out.vertices[i].double().numpy(),
            parts=parts_np,
            joint_pos=jpos[i].double().numpy(),
            joint_rot=jrot[i].double().numpy(),
            hinge_axis=axes,
            hinge_range=hinge_ranges(layer, pose[i].double().numpy(), cfg),
        )
        try:
            scene = build_closing_scene(rig, obj.mesh, obj_parts, phys)
            res = close_fingers(scene, phys)
        except (ValueError, RuntimeError, FloatingPointError) as e:
            stops.append(("-",) * NUM_JOINTS)
            failed.append(str(e))
            secs[i] = time.perf_counter() - t0
            continue
        angles[i] = res.angles
        if cfg.object_free:
            moved[i] = _object_inverse(res.object_pos, res.object_quat)
        stops.append(res.stop)
        depth[i] = res.part_depth_m
        force[i] = res.part_force_n
        failed.append(None)
        secs[i] = time.perf_counter() - t0
    with torch.no_grad():
        new_pose = apply_hinges(layer, pose, angles)
        new_go, new_tr = go.clone(), tr.clone()
        if cfg.object_free:  # the object moved: carry the hand back into its canonical frame
            new_go, new_tr = layer.transform_params(go, tr, be, torch.as_tensor(moved).float())
    return ClosedHands(
        global_orient=new_go,
        hand_pose=new_pose,
        transl=new_tr,
        betas=be.clone(),
        angles=angles,
        stops=stops,
        part_depth_m=depth,
        part_force_n=force,
        seconds=secs,
        failed=failed,
    )


__all__ = ["ClosedHands", "ClosingConfig", "apply_hinges", "close_hand", "joint_transforms"]
