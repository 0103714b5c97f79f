"""Success under six gravity directions (the DexGraspNet protocol, in MuJoCo) and the distinction rate.

The hand is held static; gravity points along +x, -x, +y, -y, +z, -z in turn (each from the same
initial state); the grasp succeeds when in every direction the object's centre of mass stays within
2 cm of its start for 1 s. ``distinction`` (the paper's "distinction rate") is that success AND a
maximum penetration depth below 5 mm.

The scene is the labelling one (``forcegrasp.model.labelling.scene.build_scene``: 16 static convex
hand-part hulls, the object free with its convex parts, 1 kg, inertia from the mesh), so that the
test and the force labels see the same contact model. Settings for evaluation (``EVAL_PHYSICS``),
stated because the protocol leaves them open (the paper ran IsaacGym):

- friction "1 0.5 0.01" with condim 3: only the sliding coefficient 1 acts;
- solref "0.02 1" (time constant 20 ms, critical damping: MuJoCo's default; no per-grasp search,
  which would tune the simulator to each grasp) and solimp "0.7 0.95 0.006 0.5 2" (labelling's);
- margin 0: contacts act only on touch (labelling uses 3 mm to forgive gaps in captured data; an
  evaluation should not hold objects by 3 mm of air);
- no damping on the object's free joint (labelling uses 1; it would slow a falling object);
- timestep 1 ms, MuJoCo's multi-CCD on, |g| = 9.81 m/s^2.

"Moves" is the largest displacement over the second (a run is stopped once it passes 2 cm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np

from forcegrasp.model.evaluate.inputs import EvalObject, ObjectLike, as_eval_object, as_hand_meshes
from forcegrasp.model.evaluate.penetration import penetration_depth
from forcegrasp.model.hand.types import HandMesh

DIRECTIONS: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("+x", (1.0, 0.0, 0.0)),
    ("-x", (-1.0, 0.0, 0.0)),
    ("+y", (0.0, 1.0, 0.0)),
    ("-y", (0.0, -1.0, 0.0)),
    ("+z", (0.0, 0.0, 1.0)),
    ("-z", (0.0, 0.0, -1.0)),
)
SUCCESS_CM = 2.0
DISTINCTION_DEPTH_MM = 5.0


def _labelling_scene() -> Any:
    from forcegrasp.model.labelling import scene

    return scene


def eval_physics() -> Any:
    """The ``PhysicsParams`` used for evaluation (see the module docstring)."""
    return _labelling_scene().hold_test_params()


@dataclass(frozen=True)
class SixDirectionResult:
    """Outcome of the six-direction test for one grasp.

    Attributes:
        success: held (< 2 cm) in all six directions; False when the run failed.
        displacement_cm: direction name -> largest displacement within the second, cm (a direction
            stopped early reports the value at which it was stopped, > 2 cm).
        penetration_depth_mm: largest depth of a hand vertex inside the object, mm.
        reason: why the run failed (scene could not be built, simulator error); None when it ran.
    """

    success: bool
    displacement_cm: dict[str, float] = field(default_factory=dict)
    penetration_depth_mm: float = float("nan")
    reason: str | None = None

    @property
    def ok(self) -> bool:
        return self.reason is None

    def __bool__(self) -> bool:
        """The success flag, so a result reads as its verdict."""
        return bool(self.success)

    @property
    def distinction(self) -> bool:
        """Success and a penetration depth below 5 mm (the paper's distinction criterion)."""
        return (
            self.success
            and math.isfinite(self.penetration_depth_mm)
            and self.penetration_depth_mm < DISTINCTION_DEPTH_MM
        )

    @property
    def n_held(self) -> int:
        """How many of the six directions held."""
        return sum(1 for v in self.displacement_cm.values() if v < SUCCESS_CM)


def _run_one(
    hand: HandMesh, eobj: EvalObject, duration_s: float, threshold_cm: float, chunk_steps: int
) -> SixDirectionResult:

    depth = penetration_depth(hand, eobj)
    scene_mod = _labelling_scene()
    params = eval_physics()
    try:
        sc = scene_mod.build_scene(hand, eobj.mesh, eobj.parts, (0.0, 0.0, -9.81), params)
    except (ValueError, RuntimeError) as e:
        return SixDirectionResult(False, {}, depth, f"scene: {e}")
    from forcegrasp.model.labelling.simulate import peak_displacements

    gravities = 9.81 * np.array([d for _, d in DIRECTIONS], dtype=np.float64)
    try:
        peak = peak_displacements(sc, gravities, duration_s, threshold_cm, chunk_steps)
    except FloatingPointError as e:
        return SixDirectionResult(False, {}, depth, str(e))
    except Exception as e:  # mujoco raises plain errors for unstable simulations
        return SixDirectionResult(False, {}, depth, f"mujoco error: {e}")
    disp_cm = {name: float(peak[i] * 100.0) for i, (name, _) in enumerate(DIRECTIONS)}
    success = all(v < threshold_cm for v in disp_cm.values())
    return SixDirectionResult(success, disp_cm, depth)


@overload
def six_direction_success(
    hand: HandMesh,
    obj: ObjectLike | EvalObject,
    duration_s: float = ...,
    threshold_cm: float = ...,
    chunk_steps: int = ...,
) -> SixDirectionResult: ...
@overload
def six_direction_success(
    hand: Any,
    obj: ObjectLike | EvalObject,
    duration_s: float = ...,
    threshold_cm: float = ...,
    chunk_steps: int = ...,
) -> SixDirectionResult | list[SixDirectionResult]: ...
def six_direction_success(
    hand: Any,
    obj: ObjectLike | EvalObject,
    duration_s: float = 1.0,
    threshold_cm: float = SUCCESS_CM,
    chunk_steps: int = 100,
) -> SixDirectionResult | list[SixDirectionResult]:
    """Whether the static hand holds the object under gravity along each of +-x, +-y, +-z.

    Args:
        hand: a ``HandMesh`` (one result) or a batch; canonical frame, metres; ``parts`` are used
            for the 16 part hulls.
        obj: the object (``GraspObject`` or a convex raw mesh in the canonical frame).
        duration_s: simulated time per direction (1 s).
        threshold_cm: the object must stay within this distance of its start (2 cm).
        chunk_steps: steps between early-stop checks (a direction is stopped once it fails).
    """
    hands, batched = as_hand_meshes(hand)
    eobj = as_eval_object(obj)
    out = [_run_one(h, eobj, duration_s, threshold_cm, chunk_steps) for h in hands]
    return out if batched else out[0]
