"""The generation methods the pipeline serves, one adapter module each, all behind the
``GraspMethod`` interface of ``.base``:

- ``physics``: the physics-only synthesizer (``model.optimize.synthesize``);
- ``palm-under``, ``heuristic-wrap``: the hand-built reference grasps (``.reference``);
- ``force-aware``: the paper's method, generator maps -> keypoints -> optimiser (``.force_aware``),
  offered when a generator checkpoint exists.

``forcegrasp.model.pipeline`` holds the registry and registers these at import.
"""

from __future__ import annotations

from forcegrasp.model.methods.base import (
    CanonicalGrasps,
    GenerationFailed,
    GraspMethod,
    MethodUnavailable,
    Progress,
    hand_layer,
)

__all__ = [
    "CanonicalGrasps",
    "GenerationFailed",
    "GraspMethod",
    "MethodUnavailable",
    "Progress",
    "hand_layer",
]
