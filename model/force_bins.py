"""The paper's force binning: a normal force (newtons) as one of ``s`` log-normal bins, and back by
soft-argmax (``ForceBins``). The generator predicts force maps as these classes."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

BINS_THRESHOLD = 0.22
"""Contact likelihood above which a point's force enters the bin statistics (protocol: 0.22)."""


@dataclass(frozen=True)
class ForceBins:
    """The paper's log-normal force binning with ``s`` bins, and its soft-argmax decoding.

    Split points (the paper): ``l_1 = 0``, ``l_{s+1} = inf`` and for ``2 <= i <= s``
    ``l_i = exp(mu + (6 (i - 2) / (s - 2) - 3) sigma)``: ``s - 2`` intervals evenly spaced in
    log-force over ``[mu - 3 sigma, mu + 3 sigma]``. Bin ``k`` (0-based) holds ``l_{k+1} <= F <
    l_{k+2}``; bin 0 (``[0, e^{mu - 3 sigma})``, ``[0, 2.2 mN)`` with the GRAB values) is the zero-force
    bin, the last bin is ``[e^{mu + 3 sigma}, inf)``.

    Decoding (the paper's soft-argmax, ``t = 0.02``): ``F = sum_k rep_k e^{v_k/t} / sum_k e^{v_k/t}``
    over representatives ``rep_k``. The paper uses bin mid-points ``(l_k + l_{k+1}) / 2``; two bins
    need a choice:
    - bin 0: representative 0 N by default (``zero_bin_midpoint=False``), so that "no force"
      decodes to exactly no force (its mid-point, 1.1 mN, summed over 2048 points would add
      2.2 N of phantom force); ``zero_bin_midpoint=True`` gives the paper's mid-point.
    - the last, unbounded bin: the mid-point of ``[l_s, l_s e^w]``, i.e. as if it were as wide
      in log-space as the others (``w = 6 sigma / (s - 2)``); 17.5 N with the GRAB values.

    Round trip (``decode(encode(F))``), measured on 200 000 samples of the log-normal itself (GRAB
    values, seed 0; ``tests/test_contact_bins.py`` checks the bounds): 99.7 % of the forces fall in
    the log-uniform range, and those come back within -23.0 % .. +42.6 % (a bin's arithmetic
    mid-point is ``(e^w - 1)/2`` = 42.6 % above its lower edge, ``(1 - e^-w)/2`` = 23 % below its
    upper edge), median absolute relative error 15.2 %, mean 16.6 %; mean absolute error 0.081 N.
    See ``roundtrip_error``.

    Attributes:
        mu: mean of log F (F in newtons) over the fitting points.
        sigma: standard deviation of log F.
        n_bins: ``s`` (16 in the paper).
        temperature: soft-argmax temperature ``t``.
        zero_bin_midpoint: decode bin 0 to its mid-point instead of 0.
    """

    mu: float = -1.808
    sigma: float = 1.4386
    n_bins: int = 16
    temperature: float = 0.02
    zero_bin_midpoint: bool = False

    def __post_init__(self) -> None:
        if self.n_bins < 3:
            raise ValueError("n_bins must be >= 3")
        if not (math.isfinite(self.mu) and math.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"mu must be finite and sigma positive, got {self.mu}, {self.sigma}")
        if not self.temperature > 0:
            raise ValueError("temperature must be positive")

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def fit(
        cls,
        forces: np.ndarray | torch.Tensor | Sequence[np.ndarray],
        contact: np.ndarray | torch.Tensor | Sequence[np.ndarray] | None = None,
        contact_threshold: float = BINS_THRESHOLD,
        n_bins: int = 16,
        temperature: float = 0.02,
    ) -> ForceBins:
        """Fit ``mu, sigma`` of ``log F`` from force maps.

        Args:
            forces: force maps, newtons: any shape, or a list of maps (flattened together).
            contact: matching contact-likelihood maps, or None. None: statistics over the points
                with ``F > 0`` (the issue's rule). Given: over the points with
                ``contact > contact_threshold`` (the protocol's 0.22) AND ``F > 0`` (log 0 is
                undefined, so zero-force points are left out in both cases).
            contact_threshold: see ``contact``.
        Returns:
            ``ForceBins``.
        """
        f = _flat(forces)
        mask = f > 0
        if contact is not None:
            c = _flat(contact)
            if c.shape != f.shape:
                raise ValueError(f"contact maps ({c.shape}) must match force maps ({f.shape})")
            mask &= c > contact_threshold
        logf = np.log(f[mask])
        if logf.size < 2:
            raise ValueError("need at least two positive forces to fit the bins")
        sigma = float(logf.std())
        if sigma <= 0:
            raise ValueError("all fitting forces are equal: sigma would be 0")
        return cls(mu=float(logf.mean()), sigma=sigma, n_bins=n_bins, temperature=temperature)

    def to_dict(self) -> dict[str, Any]:
        return {
            "mu": self.mu,
            "sigma": self.sigma,
            "n_bins": self.n_bins,
            "temperature": self.temperature,
            "zero_bin_midpoint": self.zero_bin_midpoint,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ForceBins:
        return cls(
            mu=float(d["mu"]),
            sigma=float(d["sigma"]),
            n_bins=int(d.get("n_bins", 16)),
            temperature=float(d.get("temperature", 0.02)),
            zero_bin_midpoint=bool(d.get("zero_bin_midpoint", False)),
        )

    # -- geometry of the bins --------------------------------------------------------------------
    @property
    def log_width(self) -> float:
        """Width of an interior bin in log-force, ``6 sigma / (s - 2)``."""
        return 6.0 * self.sigma / (self.n_bins - 2)

    @property
    def edges(self) -> np.ndarray:
        """(s + 1,) newtons: ``[l_1 = 0, l_2, ..., l_s, l_{s+1} = inf]``."""
        s = self.n_bins
        i = np.arange(2, s + 1)
        inner = np.exp(self.mu + (6.0 * (i - 2) / (s - 2) - 3.0) * self.sigma)
        return np.concatenate([[0.0], inner, [np.inf]])

    @property
    def representatives(self) -> np.ndarray:
        """(s,) newtons: the value each bin decodes to (see the class docstring)."""
        e = self.edges
        rep = 0.5 * (e[:-1] + e[1:])
        rep[-1] = 0.5 * e[-2] * (1.0 + math.exp(self.log_width))
        if not self.zero_bin_midpoint:
            rep[0] = 0.0
        return rep

    # -- encode / decode ---------------------------------------------------------------------------
    def index(self, forces: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        """Bin index (0..s-1) of each force (newtons, >= 0), same type as the input."""
        inner = self.edges[1:-1]
        if isinstance(forces, torch.Tensor):
            b = torch.as_tensor(inner, dtype=torch.float64, device=forces.device)
            return torch.bucketize(forces.detach().to(torch.float64), b, right=True)
        return np.searchsorted(inner, np.asarray(forces, dtype=np.float64), side="right")

    def encode(self, forces: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        """The paper's one-hot force vectors: (...,) newtons -> (..., s) float (0/1)."""
        idx = self.index(forces)
        if isinstance(idx, torch.Tensor):
            dt = (
                forces.dtype
                if isinstance(forces, torch.Tensor) and forces.is_floating_point()
                else None
            )
            return torch.nn.functional.one_hot(idx, self.n_bins).to(dt or torch.float32)
        return np.eye(self.n_bins)[idx]

    def decode(self, v: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        """Soft-argmax ``(..., s) -> (...)`` newtons (differentiable for torch input).

        ``v`` is a one-hot vector or any per-bin score vector (e.g. probabilities); the paper
        applies ``softmax(v / t)`` and averages the bin representatives.
        """
        if isinstance(v, torch.Tensor):
            if v.shape[-1] != self.n_bins:
                raise ValueError(f"last dimension must be {self.n_bins}, got {v.shape[-1]}")
            rep = torch.as_tensor(self.representatives, dtype=v.dtype, device=v.device)
            return (torch.softmax(v / self.temperature, dim=-1) * rep).sum(-1)
        a = np.asarray(v, dtype=np.float64)
        if a.shape[-1] != self.n_bins:
            raise ValueError(f"last dimension must be {self.n_bins}, got {a.shape[-1]}")
        z = a / self.temperature
        z = np.exp(z - z.max(axis=-1, keepdims=True))
        return (z * self.representatives).sum(-1) / z.sum(-1)

    def roundtrip_error(self, forces: np.ndarray) -> dict[str, float]:
        """Errors of ``decode(encode(F))`` on positive forces (newtons): relative error statistics
        inside the log-uniform range and absolute error statistics overall."""
        f = np.asarray(forces, dtype=np.float64).reshape(-1)
        f = f[f > 0]
        back = np.asarray(self.decode(self.encode(f)))
        e = self.edges
        inside = (f >= e[1]) & (f < e[-2])
        rel = (back[inside] - f[inside]) / f[inside]
        return {
            "n": float(f.size),
            "share_inside": float(inside.mean()) if f.size else 0.0,
            "rel_median_abs": float(np.median(np.abs(rel))) if rel.size else 0.0,
            "rel_mean_abs": float(np.mean(np.abs(rel))) if rel.size else 0.0,
            "rel_min": float(rel.min()) if rel.size else 0.0,
            "rel_max": float(rel.max()) if rel.size else 0.0,
            "abs_mean": float(np.mean(np.abs(back - f))) if f.size else 0.0,
        }


def _flat(x: Any) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().double().numpy().reshape(-1)
    if isinstance(x, list | tuple):
        return np.concatenate([_flat(a) for a in x]) if x else np.zeros(0)
    return np.asarray(x, dtype=np.float64).reshape(-1)
