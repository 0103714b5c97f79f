"""Force error: a predicted per-point force map against a MuJoCo re-labelling of the generated grasp.

The generated hand is labelled exactly as training data is (``forcegrasp.model.labelling
.label_grasp``: the dynamic damping-ratio search, the label frame, ``mj_contactForce``), and the
label's contacts are spread onto the object samples (``ForceLabel.force_map`` ->
``forcegrasp.model.contact.spread_forces``). Both maps are normal forces in newtons on
``obj.points`` (N,).

Reported:
- ``mae_n``: mean absolute difference over all N points, newtons;
- ``mae_support_n``: the same over the points where either map is non-zero (the contact region);
- ``relative_l1``: sum |pred - label| / sum label (inf when the label carries no force and the
  prediction does; 0 when both are empty);
- ``total_pred_n``, ``total_label_n``: the sums of the two maps, newtons.
The labelling and contact modules are imported lazily.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from forcegrasp.model.objects.types import GraspObject


@dataclass(frozen=True)
class ForceErrorResult:
    """Errors between a predicted and a re-labelled force map (newtons; see the module docstring).

    Attributes:
        mae_n, mae_support_n, relative_l1, total_pred_n, total_label_n: the numbers.
        n_support: points in the support (either map non-zero).
        label_stable: whether the re-labelling run kept the object within 5 cm.
        label_displacement_m: the re-labelling run's final displacement, metres.
        label_map: (N,) the re-labelled force map, newtons.
    """

    mae_n: float
    mae_support_n: float
    relative_l1: float
    total_pred_n: float
    total_label_n: float
    n_support: int
    label_stable: bool
    label_displacement_m: float
    label_map: np.ndarray


def compare_force_maps(predicted: np.ndarray, label: np.ndarray) -> dict[str, float]:
    """Error numbers between two (N,) force maps in newtons (see the module docstring)."""
    p = np.asarray(predicted, dtype=np.float64).reshape(-1)
    q = np.asarray(label, dtype=np.float64).reshape(-1)
    if p.shape != q.shape:
        raise ValueError(f"force maps differ in length: {p.shape} vs {q.shape}")
    if not (np.isfinite(p).all() and np.isfinite(q).all()):
        raise ValueError("force maps must be finite")
    diff = np.abs(p - q)
    support = (p != 0) | (q != 0)
    total_q = float(q.sum())
    if total_q > 0:
        rel = float(diff.sum() / total_q)
    else:
        rel = 0.0 if float(diff.sum()) == 0.0 else math.inf
    return {
        "mae_n": float(diff.mean()) if diff.size else math.nan,
        "mae_support_n": float(diff[support].mean()) if support.any() else 0.0,
        "relative_l1": rel,
        "total_pred_n": float(p.sum()),
        "total_label_n": total_q,
        "n_support": int(support.sum()),
    }


def force_error(
    predicted: np.ndarray,
    hand: Any,
    obj: GraspObject,
    gravity_mps2: tuple[float, float, float] = (0.0, 0.0, -9.81),
    search: Any = None,
    layer: Any = None,
) -> ForceErrorResult:
    """Compare ``predicted (N,)`` newtons on ``obj.points`` with a re-labelling of ``hand``.

    Args:
        predicted: (N,) predicted normal force per object sample, newtons, N = len(obj.points).
        hand: the generated hand (``HandMesh``, ``HandOutput`` of batch 1 or MANO parameters),
            canonical frame, metres.
        obj: the object.
        gravity_mps2: (3,) the acceleration, m/s^2, canonical frame.
        search: a ``forcegrasp.model.labelling.SearchConfig`` (the authors' search by default).
        layer: hand layer for MANO parameters.
    """
    try:
        from forcegrasp.model.labelling import hand_mesh_from, label_grasp
    except ImportError as e:  # pragma: no cover
        raise ImportError("force_error needs forcegrasp.model.labelling (and mujoco)") from e
    p = np.asarray(predicted, dtype=np.float64).reshape(-1)
    if p.shape != (len(obj.points),):
        raise ValueError(f"predicted must be ({len(obj.points)},) newtons, got {p.shape}")
    mesh = hand_mesh_from(hand, layer)
    label = label_grasp(mesh, obj, gravity_mps2=gravity_mps2, search=search, layer=layer)
    label_map = np.asarray(label.force_map(obj, mesh), dtype=np.float64).reshape(-1)
    nums = compare_force_maps(p, label_map)
    return ForceErrorResult(
        mae_n=nums["mae_n"],
        mae_support_n=nums["mae_support_n"],
        relative_l1=nums["relative_l1"],
        total_pred_n=nums["total_pred_n"],
        total_label_n=nums["total_label_n"],
        n_support=int(nums["n_support"]),
        label_stable=bool(label.stable),
        label_displacement_m=float(label.displacement_m),
        label_map=label_map,
    )
