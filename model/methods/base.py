"""What a generation method is (``GraspMethod``) and returns (``CanonicalGrasps``), and the hand
layer they share."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from forcegrasp.model.hand.types import HandOutput
from forcegrasp.model.objects.types import GraspObject
from forcegrasp.model.progress import Progress as Progress
from forcegrasp.model.progress import progress_span as progress_span


@dataclass
class CanonicalGrasps:
    """What a method returns for one object, canonical frame.

    Attributes:
        hand: batched hand of B grasps (canonical frame, metres).
        keypoint_parts: per grasp (K,) part ids (K may differ between grasps).
        keypoint_points: per grasp (K, 3) target points, metres.
        keypoint_forces: per grasp (K,) normal force magnitudes, newtons.
        contact, part, force: (B, N) maps over ``obj.points`` or None when the method has none.
        energies: per grasp final loss terms.
    """

    hand: HandOutput
    keypoint_parts: list[np.ndarray] | None = None
    keypoint_points: list[np.ndarray] | None = None
    keypoint_forces: list[np.ndarray] | None = None
    contact: np.ndarray | None = None
    part: np.ndarray | None = None
    force: np.ndarray | None = None
    energies: list[dict[str, float]] | None = None


class GraspMethod(Protocol):
    """A generation method. ``load`` is called once per process before use (idempotent).

    ``synthesize(obj, n, gravity, seed, progress)``: ``n`` grasps of ``obj`` in its canonical frame;
    ``gravity`` (3,) is the unit direction of gravity there (canonically (0, 0, -1))."""

    name: str

    def load(self) -> None: ...

    def synthesize(
        self, obj: GraspObject, n: int, gravity: np.ndarray, seed: int, progress: Progress | None
    ) -> CanonicalGrasps: ...


class MethodUnavailable(RuntimeError):
    """A method's code or models are missing; ``str()`` says why."""


class GenerationFailed(RuntimeError):
    """A loaded method could make no grasp for this object (for example the generator predicted no
    contact); ``str()`` says why. The input was valid: another method or seed may succeed."""


_LAYER: Any = None


def hand_layer() -> Any:
    """The hand layer every method uses: the default open hand (built once per process), or the
    one given to ``set_hand_layer``."""
    global _LAYER
    if _LAYER is None:
        from forcegrasp.model.hand import HandLayer

        _LAYER = HandLayer.default()
    return _LAYER


def set_hand_layer(layer: Any) -> None:
    """Use ``layer`` (e.g. ``HandLayer.from_mano(path)``; None: the default hand) for every later
    generation, score and label in this process. Call it before ``load_methods``."""
    global _LAYER
    _LAYER = layer
