"""The training sample (maps on object samples, one grasp each) and the v1 shard format.

``LabelledSample`` is what the trainer takes, whatever the storage. Data format v2
(``.records``) stores the grasp and its label and rebuilds these arrays on load (``.rebuild``).

v1 (``forcegrasp-data/1``, the first builds): a shard is one ``.npz`` file holding S samples of N points stacked along the first axis:
``points (S, N, 3)`` metres (canonical object frame, CoM at the origin, gravity -z), ``normals (S, N, 3)``,
``contact (S, N)`` in [0, 1], ``part (S, N)`` int 0..15, ``force (S, N)`` newtons, ``displacement_m (S,)``
(final object displacement of the labelling simulation), and ``object (S,)`` names. It holds no
hand, so a v1 shard cannot be converted to v2 (nothing to re-label or re-map from): it is still
read here (``forcegrasp train`` takes both), and a v2 build of the same objects replaces it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class LabelledSample:
    """One grasp's maps on its object's samples (see module docstring for shapes and units)."""

    points: np.ndarray
    normals: np.ndarray
    contact: np.ndarray
    part: np.ndarray
    force: np.ndarray
    displacement_m: float
    object: str = "object"
    geometry_key: str = ""  # same key, same points and normals (v2 records: object + rotation)

    @property
    def weight(self) -> float:
        """Training weight w = min(1, d_th / d) with d_th = 5 cm (paper): ``ForceLabel.sample_weight``."""
        from forcegrasp.model.labelling.types import ForceLabel  # lazy: the package imports mujoco

        return ForceLabel.sample_weight(self.displacement_m)


_FIELDS = ("points", "normals", "contact", "part", "force")


def save_samples(path: str | Path, samples: Sequence[LabelledSample]) -> None:
    """Write ``samples`` (all with the same N) to one ``.npz`` shard."""
    if not samples:
        raise ValueError("no samples to save")
    arrays: dict[str, Any] = {f: np.stack([getattr(s, f) for s in samples]) for f in _FIELDS}
    arrays["part"] = arrays["part"].astype(np.int16)
    for f in ("points", "normals", "contact", "force"):
        arrays[f] = arrays[f].astype(np.float32)
    arrays["displacement_m"] = np.array([s.displacement_m for s in samples], dtype=np.float64)
    arrays["object"] = np.array([s.object for s in samples])
    np.savez_compressed(path, **arrays)


def load_samples(path: str | Path) -> list[LabelledSample]:
    """Read a shard written by ``save_samples``."""
    with np.load(path, allow_pickle=False) as z:
        n = z["points"].shape[0]
        return [
            LabelledSample(
                points=z["points"][i],
                normals=z["normals"][i],
                contact=z["contact"][i],
                part=z["part"][i].astype(np.int64),
                force=z["force"][i],
                displacement_m=float(z["displacement_m"][i]),
                object=str(z["object"][i]),
            )
            for i in range(n)
        ]
