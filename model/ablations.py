"""The paper's force ablations (its ablation table, rows 1 and 4), as issue 11 names them.

- ``no-force`` (row 1, "no force prediction in training and inference"): a generator trained
  without the force branch (``GeneratorConfig(force_branch=False)``, recipe ``cpu-no-force``) and an
  optimiser without keypoint forces: keypoints chosen by contact geometry alone
  (``keypoints_no_force``), registered with uniform weights. The paper's row 1 has no keypoints at
  all; ours keeps force-free keypoints because the optimiser's initialisation and L_kp need them, so
  the row measures what the forces add to the keypoints, not what the keypoints add.
- ``avg-force`` (row 4, "replace force predictions with average value"): the force-aware checkpoint
  with every predicted per-point force replaced by its training mean contact force
  (``mean_contact_force_n``, written by ``train_generator``) before keypoint selection; the
  selection and the optimiser are the full method's. A cluster's force is then the mean times its
  number of points, so the stability energy still sees where contact is, not how hard.

Both draw again a grasp whose maps give no keypoint, as the full method does
(``force_aware.draw_with_keypoints``). Both return what ``force_aware.force_aware_grasps``
returns: maps, keypoint selections, the optimiser's result (canonical frame).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from forcegrasp.model.force_aware import SampledMaps, force_aware_grasps, keypoints_by_rule
from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator.network import ForceAwareGenerator
from forcegrasp.model.methods.base import Progress
from forcegrasp.model.objects.types import GraspObject

NO_FORCE_CHECKPOINT_ENV = "FORCEGRASP_NO_FORCE_CHECKPOINT"
DEFAULT_NO_FORCE_CHECKPOINT = Path(__file__).resolve().parent / "generator" / "data" / "no_force.pt"


def no_force_checkpoint_path() -> Path:
    """``$FORCEGRASP_NO_FORCE_CHECKPOINT`` or the shipped no-force checkpoint."""
    env = os.environ.get(NO_FORCE_CHECKPOINT_ENV)
    return Path(env).expanduser() if env else DEFAULT_NO_FORCE_CHECKPOINT


def with_mean_force(maps: SampledMaps, mean_force_n: float) -> SampledMaps:
    """``maps`` with every point's force set to ``mean_force_n`` newtons (the average predictor)."""
    if not np.isfinite(mean_force_n) or mean_force_n < 0:
        raise ValueError(f"the mean force must be finite and >= 0 N, got {mean_force_n}")
    mean = np.full(maps.contact.shape, float(mean_force_n))
    return dataclasses.replace(maps, force=mean, force_expected=mean.copy())


def force_free_keypoints(obj: GraspObject, maps: SampledMaps, i: int) -> Any:
    """The ``no-force`` rule (a ``force_aware.KeypointRule``): the force-free keypoint selection
    (``keypoints_no_force``) of grasp ``i`` of ``maps``, or None without a contact point."""
    from forcegrasp.model.keypoints_no_force import select_keypoints_without_forces

    kp = select_keypoints_without_forces(obj.points, obj.normals, maps.contact[i], maps.part[i])
    return kp if len(kp.parts) else None


def keypoints_without_forces(obj: GraspObject, maps: SampledMaps) -> list[Any]:
    """One force-free keypoint selection per grasp of ``maps`` (``keypoints_no_force``); raises
    ``NoContactPredicted`` for a grasp without contact points."""
    return keypoints_by_rule(obj, maps, force_free_keypoints)


def no_force_grasps(
    model: ForceAwareGenerator,
    bins: ForceBins,
    obj: GraspObject,
    n: int,
    gravity: np.ndarray,
    seed: int,
    layer: Any = None,
    optim_config: Any = None,
    candidates: int = 1,
    progress: Progress | None = None,
) -> tuple[SampledMaps, list[Any], Any]:
    """``n`` grasps of the ``no-force`` ablation; ``model`` must have no force branch. One draw per
    grasp; with ``candidates`` > 1, that many draws per grasp are optimised and each grasp keeps
    the one that holds best under many gravity directions, as ``force_aware_grasps`` ranks them
    (the draws have no keypoint energy to order them by). ``progress`` as there."""
    if model.config.force_branch:
        raise ValueError("no-force needs a generator trained without the force branch")
    return force_aware_grasps(
        model, bins, obj, n, gravity, seed, layer, optim_config, candidates, candidates,
        rule=force_free_keypoints, progress=progress,
    )  # fmt: skip


def avg_force_grasps(
    model: ForceAwareGenerator,
    bins: ForceBins,
    mean_force_n: float,
    obj: GraspObject,
    n: int,
    gravity: np.ndarray,
    seed: int,
    layer: Any = None,
    optim_config: Any = None,
    draws_per_grasp: int = 1,
    candidates: int = 1,
    progress: Progress | None = None,
) -> tuple[SampledMaps, list[Any], Any]:
    """``n`` grasps of the ``avg-force`` ablation: the full method (``force_aware_grasps``) on maps
    whose forces are all ``mean_force_n`` newtons, so that the least-energy draws
    (``draws_per_grasp`` > 1) and the candidates ranked under many gravity directions
    (``candidates`` > 1) are chosen with those forces. ``progress`` as in ``force_aware_grasps``."""
    return force_aware_grasps(
        model, bins, obj, n, gravity, seed, layer, optim_config, draws_per_grasp, candidates,
        prepare=lambda m: with_mean_force(m, mean_force_n), progress=progress,
    )  # fmt: skip
