"""The ``-ranked`` rule at another number of candidates, for the HO3D benchmark, without changing
the registered methods (``force_aware.CANDIDATES_PER_GRASP`` stays what their rows were measured
with). From the repository root, with this folder on the path so that the workers find it:

    PYTHONPATH=$PWD:$PWD/benchmarks forcegrasp benchmark ho3d \
        --method ranked_candidates:force_aware_5 --rotations 20 --seed 0 --workers 2 --out DIR

``force_aware_5``: ``ForceAwareMethod(candidates=5)``, the count that
``results/candidates_trial`` found best on training objects.
"""

from __future__ import annotations

from typing import Any

import numpy as np

_LOADED: dict[int, Any] = {}


def _method(candidates: int) -> Any:
    from forcegrasp.model.methods.force_aware import ForceAwareMethod

    if candidates not in _LOADED:
        m = ForceAwareMethod(candidates=candidates)
        m.load()
        _LOADED[candidates] = m
    return _LOADED[candidates]


def force_aware_5(obj: Any, n: int, seed: int) -> Any:
    """``n`` grasps of ``obj`` (canonical frame, gravity -z), as the benchmark calls a method."""
    return _method(5).synthesize(obj, n, np.array([0.0, 0.0, -1.0]), seed, None).hand
