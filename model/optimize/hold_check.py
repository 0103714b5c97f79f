"""A short MuJoCo hold test of a static hand, used to rank synthesized candidates.

The scene is the labelling one (``forcegrasp.model.labelling.scene.build_scene``: 16 static convex
part hulls, the object free, 1 kg) with the evaluation's contact settings (friction 1, solref
"0.02 1", the labelling solimp, margin 0, no joint damping, 1 ms step, multi-CCD), the same as
``forcegrasp.model.evaluate.six_direction.eval_physics``: both read
``labelling.scene.hold_test_params``, so a method need not import the evaluation suite. The object must stay within ``threshold_cm`` of its start for
``duration_s`` under the request's gravity and, when ``six`` is set, under gravity along each of
+-x, +-y, +-z as well (the six-direction test of the evaluation: a ranking that uses it has seen the
evaluation's own test, and a report must say so). A direction is stopped as soon as it fails.

The evaluation's displacement metric stays PyBullet, a different simulator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from forcegrasp.model.hand.types import HandMesh

if TYPE_CHECKING:
    from forcegrasp.model.labelling.scene import PhysicsParams

SIX = (
    (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0),
    (0.0, -1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0),
)  # fmt: skip


def check_physics():
    """The contact settings of the check (the evaluation's, see the module docstring)."""
    from forcegrasp.model.labelling.scene import hold_test_params

    return hold_test_params()


@dataclass(frozen=True)
class HoldResult:
    """Outcome of one hold test.

    Attributes:
        held: the object stayed within the threshold under the request's gravity.
        displacement_cm: largest displacement under the request's gravity, cm (inf on failure).
        six_held: how many of the six axis directions held (0 when not run).
        six_run: whether the six directions were run.
        seconds: wall-clock seconds of the test.
        reason: why the scene or the simulation failed, else None.
    """

    held: bool
    displacement_cm: float
    six_held: int = 0
    six_run: bool = False
    seconds: float = 0.0
    reason: str | None = None
    six_cm: tuple[float, ...] = field(default_factory=tuple)


def hold_test(
    hand: HandMesh,
    object_mesh,
    object_parts,
    gravity_unit: np.ndarray,
    duration_s: float = 1.0,
    threshold_cm: float = 2.0,
    six: bool = False,
    chunk_steps: int = 100,
    gravity_mps2: float = 9.81,
    six_duration_s: float | None = None,
    params: PhysicsParams | None = None,
) -> HoldResult:
    """Hold ``object_mesh`` (canonical frame, CoM at the origin) in the static ``hand`` for
    ``duration_s`` under ``gravity_unit`` (and for ``six_duration_s``, default ``duration_s``,
    under each of the six axis directions when ``six``). ``params``: the scene's
    ``labelling.scene.PhysicsParams`` (default ``check_physics()``, the evaluation's settings)."""
    import time

    from forcegrasp.model.labelling.scene import build_scene
    from forcegrasp.model.labelling.simulate import peak_displacements

    t0 = time.perf_counter()
    six_s = duration_s if six_duration_s is None else six_duration_s
    g = np.asarray(gravity_unit, dtype=np.float64)
    g = g / np.linalg.norm(g)
    try:
        sc = build_scene(
            hand, object_mesh, object_parts, gravity_mps2 * g, params or check_physics()
        )
    except (ValueError, RuntimeError) as e:
        return HoldResult(False, float("inf"), seconds=time.perf_counter() - t0, reason=str(e))
    # The request's direction first; the six only if it held.
    try:
        peak = peak_displacements(sc, gravity_mps2 * g[None], duration_s, threshold_cm, chunk_steps)
        if six and peak[0] * 100.0 < threshold_cm:
            six_g = gravity_mps2 * np.asarray(SIX, dtype=np.float64)
            peak = np.concatenate(
                [peak, peak_displacements(sc, six_g, six_s, threshold_cm, chunk_steps)]
            )
        else:
            peak = np.concatenate([peak, np.zeros(len(SIX) if six else 0)])
    except Exception as e:  # mujoco raises plain errors for unstable simulations
        return HoldResult(False, float("inf"), seconds=time.perf_counter() - t0, reason=str(e))
    cm = peak * 100.0
    held = bool(cm[0] < threshold_cm)
    six_run = six and held
    six_cm = tuple(float(x) for x in cm[1:]) if six_run else ()
    return HoldResult(
        held=held,
        displacement_cm=float(cm[0]),
        six_held=int(sum(x < threshold_cm for x in six_cm)),
        six_run=six_run,
        seconds=time.perf_counter() - t0,
        six_cm=six_cm,
    )


__all__ = ["SIX", "HoldResult", "check_physics", "hold_test"]
