"""``physics``: the physics-only synthesizer of ``forcegrasp.model.optimize.synthesize`` (no
learned model), adapted to ``GraspMethod``."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from forcegrasp.model.methods.base import (
    CanonicalGrasps,
    MethodUnavailable,
    Progress,
    hand_layer,
)
from forcegrasp.model.objects.types import GraspObject


class PhysicsMethod:
    """The physics-only synthesizer of ``forcegrasp.model.optimize.synthesize`` (no learned model)."""

    name = "physics"

    def load(self) -> None:
        try:
            from forcegrasp.model.optimize import synthesize
        except ImportError as e:
            raise MethodUnavailable(f"forcegrasp.model.optimize.synthesize: {e}") from e
        self._synthesize = synthesize
        hand_layer()

    def synthesize(
        self, obj: GraspObject, n: int, gravity: np.ndarray, seed: int, progress: Progress | None
    ) -> CanonicalGrasps:
        # Progress per optimisation step; a cancelled job's callback raises and stops it there.
        out = self._synthesize(
            obj,
            n,
            gravity=gravity,
            seed=seed,
            layer=hand_layer(),
            progress=progress if progress is not None else False,
            config=self.config(),
        )
        return canonical_from_synthesis(out)

    def config(self) -> Any:
        """The ``SynthConfig`` of the method (None: the synthesizer's defaults)."""
        return None


class PhysicsCheckedMethod(PhysicsMethod):
    """``physics`` with its candidates re-ranked by a MuJoCo hold test (1 s under the request's
    gravity, then the six axis directions; ``forcegrasp.model.optimize.hold_check``)."""

    name = "physics-checked"
    ranking_note = (
        "physics-checked ranks its candidates by a MuJoCo hold test that includes the six "
        "gravity directions of the evaluation's six-direction test (same scene and settings): "
        "its six-direction and distinction figures are not independent of its ranking."
    )

    def config(self) -> Any:
        from forcegrasp.model.optimize.config import checked_config

        return checked_config()


def canonical_from_synthesis(out: Any) -> CanonicalGrasps:
    """Adapt what ``optimize.synthesize`` returns to ``CanonicalGrasps``."""
    hand = getattr(out, "hand", None)
    if hand is None:
        raise TypeError(f"synthesize returned {type(out).__name__} without a .hand HandOutput")
    b = hand.batch_size

    def per_grasp(name: str) -> list[np.ndarray] | None:
        v = getattr(out, name, None)
        if v is None:
            return None
        return [np.asarray(_np(v[i])) for i in range(b)]

    energies = getattr(out, "energies", None) or getattr(out, "losses", None)
    e_list: list[dict[str, float]] | None = None
    if isinstance(energies, dict):
        e_list = [{k: float(_np(v)[i]) for k, v in energies.items()} for i in range(b)]
    elif isinstance(energies, list):
        e_list = [{k: float(v) for k, v in d.items()} for d in energies]
    return CanonicalGrasps(
        hand=hand,
        keypoint_parts=per_grasp("keypoint_parts"),
        keypoint_points=per_grasp("keypoint_points"),
        keypoint_forces=per_grasp("keypoint_forces"),
        contact=None if getattr(out, "contact", None) is None else _np(out.contact),
        part=None if getattr(out, "part", None) is None else _np(out.part),
        force=None if getattr(out, "force", None) is None else _np(out.force),
        energies=e_list,
    )


def _np(x: Any) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)
