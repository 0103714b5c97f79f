"""The paper's full method: generator -> keypoints -> keypoint-guided optimiser.

For each requested grasp the generator samples force-aware contact maps on the object's points
(contact likelihood, hand part, normal-force bin decoded by soft-argmax); the keypoints are chosen on
those maps by stability energy (``forcegrasp.model.keypoints``); the hand is fitted by the two-stage
initialisation and keypoint-guided optimisation (``forcegrasp.model.optimize.optimize_grasp``).

The network was trained with gravity along -z of the object frame, so the points are turned into a
frame where the requested gravity is -z before they go in; the maps are per point, so they need no
turning back.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator.network import ForceAwareGenerator
from forcegrasp.model.gravity import gravity_from_direction
from forcegrasp.model.methods.base import GenerationFailed
from forcegrasp.model.objects.frame import rotation_to_down, unit_gravity
from forcegrasp.model.objects.types import GraspObject

CHECKPOINT_ENV = "FORCEGRASP_GENERATOR_CHECKPOINT"
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "generator" / "data" / "force_aware.pt"


def checkpoint_path() -> Path:
    """``$FORCEGRASP_GENERATOR_CHECKPOINT`` or the shipped checkpoint."""
    env = os.environ.get(CHECKPOINT_ENV)
    return Path(env).expanduser() if env else DEFAULT_CHECKPOINT


@dataclass
class SampledMaps:
    """Generator samples for one object. Shapes: B grasps, N points.

    contact (B, N) in [0, 1]; part (B, N) int 0..15; force (B, N) newtons (soft-argmax decoded),
    None from a generator without the force branch (``GeneratorConfig.force_branch=False``)."""

    contact: np.ndarray
    part: np.ndarray
    force: np.ndarray | None


def sample_maps(
    model: ForceAwareGenerator,
    bins: ForceBins,
    obj: GraspObject,
    n: int,
    gravity: np.ndarray,
    seed: int,
) -> SampledMaps:
    """Draw ``n`` sets of maps on ``obj.points`` for gravity direction ``gravity`` (canonical frame)."""
    rot = rotation_to_down(unit_gravity(gravity))
    pts = torch.as_tensor(obj.points @ rot.T, dtype=torch.float32)
    nrm = torch.as_tensor(obj.normals @ rot.T, dtype=torch.float32)
    out = model.sample_one_object(pts, nrm, n, generator=torch.Generator().manual_seed(int(seed)))
    force = None
    if out.force_logits is not None:
        decoded = bins.decode(torch.softmax(out.force_logits, -1))
        assert isinstance(decoded, torch.Tensor)
        force = decoded.numpy().astype(np.float64)
    return SampledMaps(
        contact=out.contact.numpy().astype(np.float64),
        part=out.part.numpy().astype(np.int64),
        force=force,
    )


class NoContactPredicted(GenerationFailed):
    """The generator's maps for a grasp have no contact point, so no keypoint can be chosen."""

    @classmethod
    def for_grasp(cls, index: int, contact: np.ndarray) -> NoContactPredicted:
        """The error for grasp ``index`` whose contact map ``contact (N,)`` gave no keypoint."""
        return cls(
            f"grasp {index}: the generator predicted no contact (largest likelihood "
            f"{float(contact.max()):.3f}); is the checkpoint trained?"
        )


def keypoints_for_maps(obj: GraspObject, maps: SampledMaps, gravity_mps2: np.ndarray) -> list[Any]:
    """One keypoint selection per grasp of ``maps``; ``gravity_mps2 (3,)`` the acceleration, m/s^2,
    canonical frame.

    Raises ``NoContactPredicted`` when a grasp's maps give no keypoint (no point above the contact
    threshold), naming the largest contact likelihood the generator predicted."""
    from forcegrasp.model.keypoints import select_keypoints

    if maps.force is None:
        raise ValueError("the maps carry no force (a generator without the force branch)")
    kps = []
    for i in range(maps.contact.shape[0]):
        kp = select_keypoints(
            obj.points,
            obj.normals,
            maps.contact[i],
            maps.part[i],
            maps.force[i],
            gravity_mps2=gravity_mps2,
        )
        if len(kp.parts) == 0:
            raise NoContactPredicted.for_grasp(i, maps.contact[i])
        kps.append(kp)
    return kps


def force_aware_grasps(
    model: ForceAwareGenerator,
    bins: ForceBins,
    obj: GraspObject,
    n: int,
    gravity: np.ndarray,
    seed: int,
    layer: Any = None,
    optim_config: Any = None,
) -> tuple[SampledMaps, list[Any], Any]:
    """Maps, keypoint selections and the optimiser's result for ``n`` grasps (canonical frame);
    ``gravity`` (3,) a direction (any length: 9.81 m/s^2 along it)."""
    g_mps2 = gravity_from_direction(gravity)
    maps = sample_maps(model, bins, obj, n, g_mps2, seed)
    kps = keypoints_for_maps(obj, maps, g_mps2)
    return maps, kps, optimise_on_maps(obj, maps, kps, seed, layer, optim_config)


def optimise_on_maps(
    obj: GraspObject,
    maps: SampledMaps,
    kps: list[Any],
    seed: int,
    layer: Any = None,
    optim_config: Any = None,
) -> Any:
    """The keypoint-guided optimiser on B grasps' maps and keypoint selections (one per grasp);
    maps without force (``maps.force`` None) go in with zero force (the optimiser's losses do not
    read the force map; the keypoints carry what forces there are)."""
    from forcegrasp.model.optimize import optimize_grasp

    b = maps.contact.shape[0]
    force = maps.force if maps.force is not None else np.zeros_like(maps.contact)
    per_grasp = [(maps.contact[i], maps.part[i], force[i]) for i in range(b)]
    return optimize_grasp(
        obj, per_grasp, kps, layer=layer, batch_size=b, seed=seed, config=optim_config
    )
