"""``palm-under`` and ``heuristic-wrap``: the hand-built reference grasps of the evaluation suite
(``evaluate.reference_methods``), adapted to ``GraspMethod``."""

from __future__ import annotations

from typing import Any

import numpy as np

from forcegrasp.model.methods.base import CanonicalGrasps, Progress, hand_layer
from forcegrasp.model.objects.types import GraspObject

REFERENCE_METHODS = ("palm-under", "heuristic-wrap")


class ReferenceMethod:
    """A hand-built reference grasp of the evaluation suite (``evaluate.reference_methods``):
    ``palm-under`` (the open palm under the object) and ``heuristic-wrap`` (the palm under it with
    the fingers closed around it): no optimisation, a floor to beat, and fast."""

    def __init__(self, name: str) -> None:
        self.name = name

    def load(self) -> None:
        from forcegrasp.model.evaluate.reference_methods import REFERENCE_GRASPS

        self._fn: Any = REFERENCE_GRASPS[self.name]
        hand_layer()

    def synthesize(
        self, obj: GraspObject, n: int, gravity: np.ndarray, seed: int, progress: Progress | None
    ) -> CanonicalGrasps:
        if float(gravity[2]) > -0.999:
            raise ValueError(f"{self.name} places the palm against canonical gravity (-z) only")
        hand = self._fn(obj, n, seed, layer=hand_layer())
        if progress is not None:
            progress(1.0)
        return CanonicalGrasps(hand=hand)
