"""``force-aware``: the paper's method, generator maps -> keypoints -> keypoint-guided optimiser
(``forcegrasp.model.force_aware``), adapted to ``GraspMethod``."""

from __future__ import annotations

import numpy as np

from forcegrasp.model.methods.base import (
    CanonicalGrasps,
    MethodUnavailable,
    Progress,
    hand_layer,
)
from forcegrasp.model.objects.types import GraspObject


class ForceAwareMethod:
    """The paper's method with the checkpoint of ``force_aware.checkpoint_path()``;
    ``draws_per_grasp`` generator draws per grasp, the one of least keypoint stability energy kept
    (default ``force_aware.DRAWS_PER_GRASP``; 1: the paper's single draw). ``candidates`` > 1 (the
    registry's ``force-aware-ranked``, ``force_aware.CANDIDATES_PER_GRASP``): that many
    least-energy draws are optimised and the one whose contacts hold best under many gravity
    directions is kept (``force_aware.force_aware_grasps``)."""

    name = "force-aware"

    def __init__(self, draws_per_grasp: int | None = None, candidates: int = 1) -> None:
        from forcegrasp.model.force_aware import check_candidates, draws_per_grasp_or_default

        self.draws_per_grasp = draws_per_grasp_or_default(draws_per_grasp)
        self.candidates = check_candidates(candidates) if self.draws_per_grasp > 1 else 1
        if self.candidates > 1:
            self.name = f"{type(self).name}-ranked"

    def load(self) -> None:
        from forcegrasp.model.force_aware import checkpoint_path
        from forcegrasp.model.generator.train import load_checkpoint

        path = checkpoint_path()
        if not path.is_file():
            raise MethodUnavailable(f"no generator checkpoint at {path}")
        self._model, self._bins = load_checkpoint(path)
        hand_layer()

    def synthesize(
        self, obj: GraspObject, n: int, gravity: np.ndarray, seed: int, progress: Progress | None
    ) -> CanonicalGrasps:
        from forcegrasp.model.force_aware import force_aware_grasps

        maps, kps, res = force_aware_grasps(
            self._model, self._bins, obj, n, gravity, seed, layer=hand_layer(),
            draws_per_grasp=self.draws_per_grasp, candidates=self.candidates, progress=progress,
        )  # fmt: skip
        return CanonicalGrasps(
            hand=res.hand,
            keypoint_parts=[np.asarray(k.parts) for k in kps],
            keypoint_points=[np.asarray(k.targets) for k in kps],
            keypoint_forces=[np.asarray(k.forces) for k in kps],
            contact=maps.contact,
            part=maps.part,
            force=maps.force,
            energies=[
                {k: float(v[i]) for k, v in res.losses.items()}
                | {"kp_energy": float(kps[i].energy)}
                for i in range(n)
            ],
        )


def checkpoint_exists() -> bool:
    """Whether a generator checkpoint exists (shipped or configured)."""
    from forcegrasp.model.force_aware import checkpoint_path

    return checkpoint_path().is_file()
