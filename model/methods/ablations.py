"""``no-force`` and ``avg-force``: the paper's force ablations (``forcegrasp.model.ablations``),
adapted to ``GraspMethod``. Each is registered only when its checkpoint exists."""

from __future__ import annotations

from typing import Any

import numpy as np

from forcegrasp.model.methods.base import (
    CanonicalGrasps,
    MethodUnavailable,
    Progress,
    hand_layer,
)
from forcegrasp.model.objects.types import GraspObject


def _grasps(maps: Any, kps: list[Any], res: Any, n: int, with_forces: bool) -> CanonicalGrasps:
    return CanonicalGrasps(
        hand=res.hand,
        keypoint_parts=[np.asarray(k.parts) for k in kps],
        keypoint_points=[np.asarray(k.targets) for k in kps],
        keypoint_forces=[np.asarray(k.forces) for k in kps] if with_forces else None,
        contact=maps.contact,
        part=maps.part,
        force=maps.force,
        energies=[
            {k: float(v[i]) for k, v in res.losses.items()}
            | ({"kp_energy": float(kps[i].energy)} if with_forces else {})
            for i in range(n)
        ],
    )


class NoForceMethod:
    """Generator without the force branch, keypoints without forces (``no_force_checkpoint_path``);
    ``candidates`` > 1 (``no-force-ranked``): that many draws per grasp optimised, the one that holds
    best under many gravity directions kept."""

    name = "no-force"

    def __init__(self, candidates: int = 1) -> None:
        from forcegrasp.model.force_aware import check_candidates

        self.candidates = check_candidates(candidates)
        if self.candidates > 1:
            self.name = f"{type(self).name}-ranked"

    def load(self) -> None:
        from forcegrasp.model.ablations import no_force_checkpoint_path
        from forcegrasp.model.generator.train import load_checkpoint

        path = no_force_checkpoint_path()
        if not path.is_file():
            raise MethodUnavailable(f"no no-force generator checkpoint at {path}")
        model, bins = load_checkpoint(path)
        if model.config.force_branch:
            raise MethodUnavailable(
                f"{path} has a force branch: no-force needs a generator trained without it "
                "(forcegrasp train --config cpu-no-force)"
            )
        self._model, self._bins = model, bins
        hand_layer()

    def synthesize(
        self, obj: GraspObject, n: int, gravity: np.ndarray, seed: int, progress: Progress | None
    ) -> CanonicalGrasps:
        from forcegrasp.model.ablations import no_force_grasps

        maps, kps, res = no_force_grasps(
            self._model, self._bins, obj, n, gravity, seed, layer=hand_layer(),
            candidates=self.candidates, progress=progress,
        )  # fmt: skip
        return _grasps(maps, kps, res, n, with_forces=False)


class AvgForceMethod:
    """The force-aware checkpoint with its forces replaced by the training mean contact force; the
    same choice among ``draws_per_grasp`` draws as ``force-aware``, by the energy of those forces,
    and with ``candidates`` > 1 the same ranking of optimised candidates (``avg-force-ranked``)."""

    name = "avg-force"

    def __init__(self, draws_per_grasp: int | None = None, candidates: int = 1) -> None:
        from forcegrasp.model.force_aware import check_candidates, draws_per_grasp_or_default

        self.draws_per_grasp = draws_per_grasp_or_default(draws_per_grasp)
        self.candidates = check_candidates(candidates) if self.draws_per_grasp > 1 else 1
        if self.candidates > 1:
            self.name = f"{type(self).name}-ranked"

    def load(self) -> None:
        from forcegrasp.model.force_aware import checkpoint_path
        from forcegrasp.model.generator.train import checkpoint_info, load_checkpoint

        path = checkpoint_path()
        if not path.is_file():
            raise MethodUnavailable(f"no generator checkpoint at {path}")
        mean = checkpoint_info(path).mean_contact_force_n
        if mean is None:
            raise MethodUnavailable(
                f"{path} records no training mean contact force (written before "
                "mean_contact_force_n existed): retrain or re-save it with the mean"
            )
        self._model, self._bins = load_checkpoint(path)
        if not self._model.config.force_branch:
            raise MethodUnavailable(f"{path} has no force branch: avg-force needs the full one")
        self._mean = mean
        hand_layer()

    def synthesize(
        self, obj: GraspObject, n: int, gravity: np.ndarray, seed: int, progress: Progress | None
    ) -> CanonicalGrasps:
        from forcegrasp.model.ablations import avg_force_grasps

        maps, kps, res = avg_force_grasps(
            self._model, self._bins, self._mean, obj, n, gravity, seed, layer=hand_layer(),
            draws_per_grasp=self.draws_per_grasp, candidates=self.candidates, progress=progress,
        )  # fmt: skip
        return _grasps(maps, kps, res, n, with_forces=True)


def no_force_checkpoint_exists() -> bool:
    from forcegrasp.model.ablations import no_force_checkpoint_path

    return no_force_checkpoint_path().is_file()
