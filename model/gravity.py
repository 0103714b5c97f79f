"""Gravity as an acceleration: the one check that every physics function taking ``gravity_mps2``
applies.

The project gives the two quantities two names. ``gravity`` is a *direction* (any length, normalised
where it is used: REST, SDK, CLI, ``load_object``, ``pipeline.generate``, ``synthesize``).
``gravity_mps2`` is an *acceleration* in m/s^2 (``stability_energy``, ``select_keypoints``,
``label_grasp``, the optimiser, ``force_closure_qp``, ``force_error``). A unit vector passed where an
acceleration is expected would silently simulate 1 m/s^2, so ``check_gravity_mps2`` refuses any
magnitude under ``MIN_GRAVITY_MPS2`` unless the caller says so (``allow_weak=True``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

STANDARD_GRAVITY_MPS2 = 9.81
"""The protocol's gravitational acceleration, m/s^2."""
MIN_GRAVITY_MPS2 = 2.0
"""Below this magnitude (m/s^2) a ``gravity_mps2`` is taken for a mistaken unit direction (which
has 1, give or take rounding); a weaker field on purpose needs ``allow_weak``."""


class WeakGravityError(ValueError):
    """A ``gravity_mps2`` weaker than ``MIN_GRAVITY_MPS2``: most likely a unit direction."""


def check_gravity_mps2(
    gravity_mps2: Sequence[float] | np.ndarray | torch.Tensor,
    *,
    allow_weak: bool = False,
    name: str = "gravity_mps2",
) -> None:
    """Raise ``WeakGravityError`` if any (..., 3) row of ``gravity_mps2`` (m/s^2) is shorter than
    ``MIN_GRAVITY_MPS2`` (and ``ValueError`` if it is not finite), unless ``allow_weak``."""
    if isinstance(gravity_mps2, torch.Tensor):
        norms = gravity_mps2.detach().double().reshape(-1, 3).norm(dim=-1).cpu().numpy()
    else:
        g = np.asarray(gravity_mps2, dtype=np.float64)
        if g.size % 3 or g.size == 0:
            raise ValueError(f"{name} must be (..., 3) m/s^2, got shape {g.shape}")
        norms = np.linalg.norm(g.reshape(-1, 3), axis=-1)
    if not np.isfinite(norms).all():
        raise ValueError(f"{name} must be finite, got {gravity_mps2!r}")
    if not allow_weak and (norms < MIN_GRAVITY_MPS2).any():
        weakest = float(norms.min())
        raise WeakGravityError(
            f"{name} is an acceleration in m/s^2 but has magnitude {weakest:g}: a unit direction? "
            f"Pass e.g. {STANDARD_GRAVITY_MPS2} * direction (gravity_from_direction), or "
            "allow_weak_gravity=True to simulate a field under "
            f"{MIN_GRAVITY_MPS2:g} m/s^2 on purpose"
        )


def gravity_from_direction(
    direction: Sequence[float] | np.ndarray, magnitude_mps2: float = STANDARD_GRAVITY_MPS2
) -> np.ndarray:
    """(3,) m/s^2: ``magnitude_mps2`` along the (any-length, non-zero) ``direction``."""
    d = np.asarray(direction, dtype=np.float64).reshape(3)
    norm = float(np.linalg.norm(d))
    if not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"gravity direction must be finite and non-zero, got {direction!r}")
    return magnitude_mps2 * d / norm
