"""``label_grasp``: from a hand and an object to the point-contact force label of the grasp."""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from forcegrasp.model.hand.types import HandMesh, HandOutput
from forcegrasp.model.labelling.readout import read_contacts
from forcegrasp.model.labelling.scene import PhysicsParams, build_scene
from forcegrasp.model.labelling.search import search_dampratio
from forcegrasp.model.labelling.simulate import label_step
from forcegrasp.model.labelling.types import ForceLabel, SearchConfig

if TYPE_CHECKING:  # pragma: no cover
    from forcegrasp.model.objects.types import GraspObject


def hand_mesh_from(hand: Any, layer: Any = None) -> HandMesh:
    """The ``HandMesh`` of ``hand``.

    Args:
        hand: a ``HandMesh``; a ``HandOutput`` of batch 1; or MANO-format parameters (a mapping or an
            object with ``global_orient (3,)``, ``hand_pose (45,)``, optional ``betas (10,)``,
            ``transl (3,)``: axis-angle radians and metres, such as ``forcegrasp.api.HandParams``),
            posed with ``layer`` (default ``HandLayer.default()``).
        layer: the hand layer for parameters.
    """
    if isinstance(hand, HandMesh):
        return hand
    if isinstance(hand, HandOutput):
        if hand.batch_size != 1:
            raise ValueError(
                f"label one grasp at a time: got a HandOutput of batch {hand.batch_size}"
            )
        return hand.mesh(0)
    params = hand if isinstance(hand, Mapping) else getattr(hand, "__dict__", None)
    if params is None or "global_orient" not in params or "hand_pose" not in params:
        raise TypeError(
            "hand must be a HandMesh, a HandOutput of batch 1, or MANO-format parameters "
            f"(global_orient, hand_pose, betas, transl); got {type(hand).__name__}"
        )
    return pose_hand(params, layer)


def pose_hand(params: Mapping[str, Any], layer: Any = None) -> HandMesh:
    """Pose MANO-format ``params`` (see ``hand_mesh_from``) with ``layer`` into a ``HandMesh``."""
    import torch

    if layer is None:
        from forcegrasp.model.hand import HandLayer  # type: ignore[attr-defined]

        layer = HandLayer.default()
    model = params.get("model")
    if model is not None and model != getattr(layer, "name", model):
        raise ValueError(f"hand model {model!r} does not match the hand layer {layer.name!r}")

    def vec(name: str, n: int, required: bool) -> torch.Tensor | None:
        v = params.get(name)
        if v is None:
            if required:
                raise ValueError(f"hand parameters lack {name!r}")
            return None
        a = np.asarray(v, dtype=np.float64).reshape(-1)
        if a.shape != (n,) or not np.all(np.isfinite(a)):
            raise ValueError(f"hand parameter {name!r} must be {n} finite numbers, got {a.shape}")
        return torch.as_tensor(a, dtype=torch.float32)[None]

    with torch.no_grad():
        out = layer(
            global_orient=vec("global_orient", 3, True),
            hand_pose=vec("hand_pose", 45, True),
            betas=vec("betas", 10, False),
            transl=vec("transl", 3, False),
        )
    return out.mesh(0)


def label_grasp(
    hand: Any,
    obj: GraspObject,
    gravity_mps2: tuple[float, float, float] | np.ndarray = (0.0, 0.0, -9.81),
    search: SearchConfig | None = None,
    seed: int = 0,
    physics: PhysicsParams | None = None,
    layer: Any = None,
    allow_weak_gravity: bool = False,
) -> ForceLabel:
    """Simulate the grasp in MuJoCo, search the contact damping ratio, read out the force label.

    Args:
        hand: the hand in the object's canonical frame (metres): a ``HandMesh``, a ``HandOutput`` of
            batch 1, or MANO-format parameters (see ``hand_mesh_from``).
        obj: the object (canonical frame: metres, centre of mass at the origin).
        gravity_mps2: (3,) the acceleration, m/s^2, in the canonical frame (not a unit direction:
            under 2 m/s^2 raises ``WeakGravityError`` unless ``allow_weak_gravity``).
        search: search settings (the authors' protocol by default).
        seed: recorded in the label. The simulation and the search are deterministic (no random
            draw anywhere), so the same inputs give the same label whatever the seed.
        physics: contact and solver settings (the authors' by default).
        layer: the hand layer used to pose parameters (default ``HandLayer.default()``).

    Returns:
        the ``ForceLabel``.
    """
    cfg = search or SearchConfig()
    t0 = time.perf_counter()
    mesh = hand_mesh_from(hand, layer)
    scene = build_scene(
        mesh, obj.mesh, obj.convex_parts(), gravity_mps2, physics, allow_weak_gravity
    )
    result = search_dampratio(scene, cfg)
    r, b = result.rollouts, result.best
    n_run = int(r.n_steps_run[b])
    step = label_step(scene, r.states[b], r.displacement_m[b], n_run, cfg.window_m)
    contacts = read_contacts(scene, r.states[b, step], result.dampratio)
    final = float(r.final_displacement_m[b])
    max_disp = float(r.max_displacement_m[b])
    params = {
        "mode": cfg.mode,
        "dampratio": result.dampratio,
        "timeconst_s": scene.params.timeconst_s,
        "candidates": len(r.dampratios),
        "coarse_candidates": result.coarse_count,
        "steps_simulated": int(r.n_steps_run.sum()),
        "max_displacement_m": max_disp,
        # after 35 steps (35 ms at 1 ms), beside the 1 s final one: the data v2 records keep both
        "displacement_35_steps_m": float(r.displacement_m[b, min(35, n_run)]),
        "skipped_parts": list(scene.skipped_parts),
        "hand_geoms": len(scene.geom_part),
        "object_geoms": len(scene.object_geoms),
        "seed": int(seed),
        "seconds": time.perf_counter() - t0,
    }
    return ForceLabel(
        contacts=contacts,
        displacement_m=final,
        stable=bool(max_disp <= cfg.unstable_m),
        params=params,
        weight=ForceLabel.sample_weight(final),
        label_step=step,
    )
