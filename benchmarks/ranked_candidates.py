"""The ``-ranked`` rule at a given number of candidates, for the HO3D benchmark, independent of
the registered methods' count (``force_aware.CANDIDATES_PER_GRASP``). The README's 5-candidate
rows without the depth guard (``results/ho3d_*-ranked5_r20``) were made this way at code
``1c7edd3``, before 5 became that count and before the guard (``force_aware.RANKING_MAX_DEPTH_MM``).
On later code these functions run the rule as it is, guard included: at 5 candidates, the same as
the registered ``-ranked`` names. From the repository root, with this folder on the path so that
the workers find it:

    PYTHONPATH=$PWD:$PWD/benchmarks forcegrasp benchmark ho3d \
        --method ranked_candidates:force_aware_5 --rotations 20 --seed 0 --workers 2 --out DIR

``force_aware_5``: ``ForceAwareMethod(candidates=5)``, the count that
``results/candidates_trial`` found best on training objects; ``avg_force_5`` and ``no_force_5``:
the two ablations under the same rule.
"""

from __future__ import annotations

from typing import Any

import numpy as np

_LOADED: dict[Any, Any] = {}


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


def _ablation(name: str, candidates: int) -> Any:
    from forcegrasp.model.methods.ablations import AvgForceMethod, NoForceMethod

    key = (name, candidates)
    if key not in _LOADED:
        cls = AvgForceMethod if name == "avg-force" else NoForceMethod
        m = cls(candidates=candidates)
        m.load()
        _LOADED[key] = m
    return _LOADED[key]


def avg_force_5(obj: Any, n: int, seed: int) -> Any:
    """``avg-force`` under the same rule with 5 candidates (``AvgForceMethod(candidates=5)``)."""
    return _ablation("avg-force", 5).synthesize(obj, n, np.array([0.0, 0.0, -1.0]), seed, None).hand


def no_force_5(obj: Any, n: int, seed: int) -> Any:
    """``no-force`` under the same rule, its first 5 draws (``NoForceMethod(candidates=5)``)."""
    return _ablation("no-force", 5).synthesize(obj, n, np.array([0.0, 0.0, -1.0]), seed, None).hand
