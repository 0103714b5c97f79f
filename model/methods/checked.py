"""``force-aware-checked``, ``avg-force-checked``, ``no-force-checked``: a generator method's grasps
ranked as ``physics-checked`` ranks its candidates.

The wrapped method makes ``CANDIDATES_PER_GRASP`` times the grasps asked for (generator maps ->
keypoints -> optimiser, as it always does). The physics synthesizer's checked ranking then orders
them (``optimize.synthesize.checked_ranking`` under ``optimize.config.checked_config()``: the QP score
with its opposition and tray penalties, then a MuJoCo hold test of 1 s under the request's gravity
and the six axis directions), and the ``n`` first are returned with their maps and keypoints. The
ranking is the same for the full method and its ablations, so their rows compare like for like.

The six directions are those of the evaluation's six-direction test (same scene, same settings):
a distinction figure of these methods is not independent of their ranking, as for
``physics-checked``.

``force-aware-held``, ``avg-force-held``, ``no-force-held``: the same ranking with the hold test
under the request's gravity only (``SynthConfig.hold_check_six=False``). That direction is one of
the evaluation's six (world -z in the benchmark); the other five play no part in the ranking, so
their distinction figure tests five directions the method never looked at.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from forcegrasp.model.methods.base import (
    CanonicalGrasps,
    GraspMethod,
    Progress,
    hand_layer,
    progress_span,
)
from forcegrasp.model.objects.types import GraspObject

# Generator candidates per returned grasp. Not tuned: 8 keeps a benchmark grasp at about the cost of
# the paper's method at batch 8 plus up to 8 hold tests.
CANDIDATES_PER_GRASP = 8

RANKING_NOTE = (
    "{name} ranks its generator's candidates by a MuJoCo hold test that includes the six "
    "gravity directions of the evaluation's six-direction test (same scene and settings): "
    "its six-direction and distinction figures are not independent of its ranking."
)

HELD_NOTE = (
    "{name} ranks its generator's candidates by a 1 s MuJoCo hold test under the request's "
    "gravity only (the scene and settings of the evaluation's six-direction test): that one of the "
    "six directions is shared with the evaluation, the other five are not used by the ranking."
)


def variant_name(base_name: str, six_directions: bool) -> str:
    """The registered name of ``base_name``'s checked variant: ``<base>-checked`` with the six
    directions in the hold test, ``<base>-held`` without them."""
    return f"{base_name}-{'checked' if six_directions else 'held'}"


def _pick(values: Sequence[Any] | None, order: Sequence[int]) -> list[Any] | None:
    return None if values is None else [values[i] for i in order]


def select_grasps(grasps: CanonicalGrasps, order: Sequence[int]) -> CanonicalGrasps:
    """The grasps ``order`` (indices into the batch, in that order) of ``grasps``; every per-grasp
    field (hand, keypoints, maps ``(B, N)``, energies) follows."""
    idx = np.asarray(order, dtype=np.int64)
    h = grasps.hand
    hand = replace(
        h,
        vertices=h.vertices[idx],
        joints=h.joints[idx],
        global_orient=h.global_orient[idx],
        hand_pose=h.hand_pose[idx],
        betas=h.betas[idx],
        transl=h.transl[idx],
    )
    return CanonicalGrasps(
        hand=hand,
        keypoint_parts=_pick(grasps.keypoint_parts, order),
        keypoint_points=_pick(grasps.keypoint_points, order),
        keypoint_forces=_pick(grasps.keypoint_forces, order),
        contact=None if grasps.contact is None else grasps.contact[idx],
        part=None if grasps.part is None else grasps.part[idx],
        force=None if grasps.force is None else grasps.force[idx],
        energies=_pick(grasps.energies, order),
    )


class CheckedMethod:
    """Method ``base`` with ``candidates_per_grasp`` candidates per grasp and the checked ranking
    (see the module docstring). Registered as ``<base name>-checked``; with ``six_directions``
    False, the hold test runs under the request's gravity only, registered as
    ``<base name>-held``."""

    def __init__(
        self,
        base: GraspMethod,
        candidates_per_grasp: int = CANDIDATES_PER_GRASP,
        six_directions: bool = True,
    ) -> None:
        if candidates_per_grasp < 1:
            raise ValueError("candidates_per_grasp must be >= 1")
        self.base = base
        self.candidates_per_grasp = candidates_per_grasp
        self.six_directions = six_directions
        self.name = variant_name(base.name, six_directions)

    def load(self) -> None:
        self.base.load()
        hand_layer()

    def synthesize(
        self, obj: GraspObject, n: int, gravity: np.ndarray, seed: int, progress: Progress | None
    ) -> CanonicalGrasps:
        from forcegrasp.model.optimize.config import checked_config
        from forcegrasp.model.optimize.synthesize import checked_ranking

        if n < 1:
            raise ValueError("n must be >= 1")
        g = np.asarray(gravity, dtype=np.float64).reshape(3)
        g_unit = g / np.linalg.norm(g)
        sub = progress_span(progress, 0.0, 0.8)  # generation is most of the time: 80 % of the bar
        pool = self.base.synthesize(obj, n * self.candidates_per_grasp, g_unit, seed, sub)
        cfg = checked_config().with_(hold_check_six=self.six_directions)
        order, recs = checked_ranking(
            obj, pool.hand, g_unit, n, cfg, progress_span(progress, 0.8, 1.0)
        )
        energies = pool.energies or [{} for _ in recs]
        pool = replace(
            pool, energies=[e | r["energies"] for e, r in zip(energies, recs, strict=True)]
        )
        if progress is not None:
            progress(1.0)
        return select_grasps(pool, order[:n])


def checked(
    method_class: type, six_directions: bool = True, **base_kwargs: Any
) -> Callable[[], CheckedMethod]:
    """The registry's factory of the checked variant of ``method_class(**base_kwargs)`` (a method
    class with a ``name``), or of its ``-held`` variant when ``six_directions`` is False; it carries
    the ``ranking_note`` that the benchmark prints beside its figures."""

    def make() -> CheckedMethod:
        return CheckedMethod(method_class(**base_kwargs), six_directions=six_directions)

    note = RANKING_NOTE if six_directions else HELD_NOTE
    make.ranking_note = note.format(name=variant_name(method_class.name, six_directions))  # type: ignore[attr-defined]
    return make
