"""Two reference grasp "methods" built by a fixed rule, so that later methods have a floor to beat.

Neither learns or optimises anything; both are named for what they do.

- ``palm-under``: the relaxed (mean-pose) hand, palm facing up (+z, against gravity), its palm centre
  straight under the object's centre of mass, raised along +z until some hand vertex is
  ``gap_m`` (1 mm) from the object (exact vertical ray casts from every vertex); the spin about the
  vertical is random (from the seed). The object rests on the open palm: a tray.
- ``heuristic-wrap``: ``palm-under``, then each finger (thumb included) is flexed at all three of
  its joints, from the mean pose towards its flexion limit in 20 equal steps, and stops at the first
  step at which one of its vertices is within 1 mm of the object (or at the step before, when
  that step already sinks more than 1 mm in; fully flexed when it never touches).

Palm geometry comes from the hand model itself: the palm normal (towards the palm side) is
``(index1 - pinky1) x (middle1 - wrist)`` of the mean-pose joints (a right hand, as
``forcegrasp.model.hand.limits`` defines it); the palm centre is ``layer.part_centres[0]``. Flexion
is about each joint's anatomical flexion axis (``layer.joint_frames[:, :, 0]``, limits from
``forcegrasp.model.hand.limits``).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import torch

from forcegrasp.model.evaluate.penetration import signed_distance_m
from forcegrasp.model.hand.batch import forward_stacked
from forcegrasp.model.hand.constants import FINGER_JOINTS, FINGERS
from forcegrasp.model.hand.types import HandOutput
from forcegrasp.model.objects.types import GraspObject

GAP_M = 0.001
CONTACT_M = 0.001
CLOSE_STEPS = 20


@functools.lru_cache(maxsize=1)
def _default_layer() -> Any:
    from forcegrasp.model.hand import HandLayer

    return HandLayer.default()


def palm_frame(layer: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Palm geometry of the mean-pose hand (zero global pose).

    Returns:
        normal (3,) unit, towards the palm side; finger direction (3,) unit, wrist -> middle1,
        orthogonalised to the normal; palm centre (3,) metres; root joint j0 (3,) metres.
    """
    with torch.no_grad():
        out = layer(hand_pose=layer.mean_pose[None])
    k = out.joints[0].double().numpy()
    s = k[FINGER_JOINTS["index"][0]] - k[FINGER_JOINTS["pinky"][0]]
    f = k[FINGER_JOINTS["middle"][0]] - k[0]
    n = np.cross(s, f)
    n /= np.linalg.norm(n)
    if "left" in str(getattr(layer, "name", "")).lower():
        n = -n
    f = f - (f @ n) * n
    f /= np.linalg.norm(f)
    centre = layer.part_centres[0].double().numpy()
    return n, f, centre, k[0]


def palm_up_rotation(normal: np.ndarray, finger: np.ndarray, yaw: float) -> np.ndarray:
    """(3, 3) rotation taking the palm normal to +z and the finger direction to (cos yaw, sin yaw, 0)."""
    h = np.stack([finger, np.cross(normal, finger), normal], axis=1)
    t1 = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    t3 = np.array([0.0, 0.0, 1.0])
    t = np.stack([t1, np.cross(t3, t1), t3], axis=1)
    return t @ h.T


def upward_clearance_m(points: np.ndarray, obj: GraspObject) -> float:
    """Smallest distance (metres) any of ``points (P, 3)`` can move along +z before meeting the
    object (exact ray casts); inf when no ray hits."""
    origins = np.asarray(points, dtype=np.float64)
    dirs = np.tile([0.0, 0.0, 1.0], (len(origins), 1))
    locs, idx, _ = obj.mesh.ray.intersects_location(origins, dirs, multiple_hits=True)
    if len(idx) == 0:
        return float("inf")
    lift = locs[:, 2] - origins[idx, 2]
    lift = lift[lift >= 0]
    return float(lift.min()) if lift.size else float("inf")


def _rotvec(r: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return np.asarray(Rotation.from_matrix(r).as_rotvec())


def palm_under_params(
    obj: GraspObject, yaw: float, layer: Any, gap_m: float = GAP_M
) -> dict[str, np.ndarray]:
    """MANO-format parameters of the ``palm-under`` grasp (canonical frame): global_orient (3,),
    hand_pose (45,) the mean pose, betas (10,) zero, transl (3,) metres."""
    n, f, centre, j0 = palm_frame(layer)
    r = palm_up_rotation(n, f, yaw)
    go = _rotvec(r)
    pose = layer.mean_pose.double().numpy()
    # v = R (v_posed - j0) + j0 + t: first the palm centre at the origin (under the centre of mass)...
    transl = -r @ (centre - j0) - j0
    with torch.no_grad():
        out = layer(
            global_orient=torch.as_tensor(go[None], dtype=torch.float32),
            hand_pose=torch.as_tensor(pose[None], dtype=torch.float32),
            transl=torch.as_tensor(transl[None], dtype=torch.float32),
        )
    verts = out.vertices[0].double().numpy()
    # ...then lowered until the whole hand is 1 cm below the object, and raised to touch it.
    drop = float(verts[:, 2].max() - obj.mesh.vertices[:, 2].min()) + 0.01
    verts[:, 2] -= drop
    transl = transl - np.array([0.0, 0.0, drop])
    lift = upward_clearance_m(verts, obj)
    if not np.isfinite(lift):  # no vertex is under the object (cannot happen for a centred palm)
        lift = drop
    transl = transl + np.array([0.0, 0.0, lift - gap_m])
    return {
        "global_orient": go,
        "hand_pose": pose,
        "betas": np.zeros(10),
        "transl": transl,
    }


def _finger_vertex_masks(layer: Any) -> dict[str, np.ndarray]:
    parts = layer.parts.numpy()
    return {f: np.isin(parts, FINGER_JOINTS[f]) for f in FINGERS}


def closed_pose(layer: Any, closure: dict[str, float]) -> np.ndarray:
    """(45,) pose: the mean pose with each finger's flexion moved a share ``closure[f]`` in [0, 1]
    of the way to its flexion limit (all three joints of the finger)."""
    from forcegrasp.model.hand.limits import local_limits, local_mean_pose, to_components

    local = local_mean_pose()
    _, upper = local_limits()
    for finger, joints in FINGER_JOINTS.items():
        s = float(np.clip(closure.get(finger, 0.0), 0.0, 1.0))
        for j in joints:
            local[j, 0] = local[j, 0] + s * (upper[j, 0] - local[j, 0])
    frames = layer.joint_frames.double().numpy()
    return to_components(frames, local)


def wrap_params(
    obj: GraspObject,
    yaw: float,
    layer: Any,
    steps: int = CLOSE_STEPS,
    contact_m: float = CONTACT_M,
) -> dict[str, np.ndarray]:
    """``palm-under`` parameters with the fingers closed by the rule of the module docstring."""
    base = palm_under_params(obj, yaw, layer)
    shares = np.linspace(0.0, 1.0, steps + 1)
    poses = np.stack([closed_pose(layer, {f: s for f in FINGERS}) for s in shares])
    b = len(shares)
    with torch.no_grad():
        out = layer(
            global_orient=torch.as_tensor(
                np.tile(base["global_orient"], (b, 1)), dtype=torch.float32
            ),
            hand_pose=torch.as_tensor(poses, dtype=torch.float32),
            transl=torch.as_tensor(np.tile(base["transl"], (b, 1)), dtype=torch.float32),
        )
    verts = out.vertices.double().numpy()  # (b, V, 3)
    masks = _finger_vertex_masks(layer)
    sd = signed_distance_m(verts.reshape(-1, 3), obj.mesh).reshape(b, -1)
    closure: dict[str, float] = {}
    for finger, mask in masks.items():
        dmin = sd[:, mask].min(axis=1)  # (b,)
        touching = np.flatnonzero(dmin < contact_m)
        if touching.size == 0:
            closure[finger] = 1.0
            continue
        k = int(touching[0])
        if dmin[k] < -contact_m and k > 0:
            k -= 1
        closure[finger] = float(shares[k])
    return {**base, "hand_pose": closed_pose(layer, closure)}


def _yaws(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(int(seed)).uniform(0.0, 2.0 * np.pi, size=int(n))


def palm_under(obj: GraspObject, n: int, seed: int, layer: Any = None) -> HandOutput:
    """``n`` palm-under grasps (module docstring), canonical frame; deterministic for ``seed``."""
    layer = layer or _default_layer()
    return forward_stacked(layer, [palm_under_params(obj, y, layer) for y in _yaws(n, seed)])


def heuristic_wrap(obj: GraspObject, n: int, seed: int, layer: Any = None) -> HandOutput:
    """``n`` heuristic-wrap grasps (module docstring), canonical frame; deterministic for ``seed``."""
    layer = layer or _default_layer()
    return forward_stacked(layer, [wrap_params(obj, y, layer) for y in _yaws(n, seed)])


REFERENCE_GRASPS = {"palm-under": palm_under, "heuristic-wrap": heuristic_wrap}
"""The reference methods by name (served through ``forcegrasp.model.methods.reference``)."""
