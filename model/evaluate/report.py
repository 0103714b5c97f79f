"""A report over many scored grasps: mean, std and counts per metric, JSON and Markdown.

Conventions: a run that failed (NaN) is left out of means and standard deviations and counted in
``n_failed``; in rates (stable, six-direction, distinction, contact) a failed run counts as a failure
(the denominator is every grasp). Standard deviations are population ones (ddof 0).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from forcegrasp.model.evaluate.diversity import DiversityResult, diversity
from forcegrasp.model.evaluate.scoring import GraspScore

# name -> (GraspScore field, unit, label)
VALUE_METRICS: dict[str, tuple[str, str, str]] = {
    "displacement_cm": ("displacement_cm", "cm", "simulation displacement, 35 steps (PyBullet)"),
    "displacement_1s_cm": ("displacement_1s_cm", "cm", "simulation displacement, 1 s (PyBullet)"),
    "penetration_volume_cm3": (
        "penetration_volume_cm3", "cm^3", "intersection volume, sealed hand and object",
    ),
    "penetration_voxel_cm3": (
        "penetration_voxel_cm3", "cm^3", "GraspTTA surface-voxel penetration (5 mm voxels)",
    ),
    "penetration_depth_mm": ("penetration_depth_mm", "mm", "max penetration depth"),
    "six_direction_held": ("six_direction_held", "of 6", "gravity directions held (MuJoCo)"),
}  # fmt: skip
RATE_METRICS: dict[str, tuple[str, str]] = {
    "stable": ("stable", "stable rate, displacement < 2 cm at 35 steps"),
    "stable_1s": ("stable_1s", "stable rate, displacement < 2 cm at 1 s"),
    "six_direction": ("six_direction", "held in all six gravity directions (< 2 cm, 1 s)"),
    "distinction": ("distinction", "distinction rate: six-direction success and depth < 5 mm"),
    "contact": ("in_contact", "contact ratio: a hand vertex within 5 mm or inside"),
}


@dataclass(frozen=True)
class ValueSummary:
    """mean/std over the grasps that produced a number; ``n_failed`` did not (NaN)."""

    mean: float
    std: float
    median: float
    n: int
    n_failed: int
    unit: str = ""


@dataclass(frozen=True)
class RateSummary:
    """Share of all grasps that passed, in percent (a failed run counts as not passing)."""

    percent: float
    count: int
    n: int


def summarise_values(values: Sequence[float], unit: str = "") -> ValueSummary:
    """Mean, std (ddof 0), median of the finite values; non-finite ones counted as failed."""
    a = np.asarray(values, dtype=np.float64)
    ok = a[np.isfinite(a)]
    if ok.size == 0:
        return ValueSummary(math.nan, math.nan, math.nan, 0, int(a.size), unit)
    return ValueSummary(
        float(ok.mean()), float(ok.std()), float(np.median(ok)), int(ok.size),
        int(a.size - ok.size), unit,
    )  # fmt: skip


def summarise_rate(flags: Sequence[bool]) -> RateSummary:
    n = len(flags)
    c = int(sum(bool(f) for f in flags))
    return RateSummary(100.0 * c / n if n else math.nan, c, n)


def _nan_to_none(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_nan_to_none(v) for v in x]
    return x


def _none_to_nan(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (math.nan if v is None else v) for k, v in d.items()}


@dataclass
class Report:
    """Summary of a set of scored grasps.

    Attributes:
        n_grasps: number of grasps.
        values: metric -> ``ValueSummary`` (see ``VALUE_METRICS``).
        rates: metric -> ``RateSummary`` (see ``RATE_METRICS``).
        diversity: entropy and cluster size over all grasps (None when joints were not given).
        failures: failure reason -> count (PyBullet and MuJoCo runs).
        meta: free-form description (method, seed, objects, protocol...); ``distinction_note``,
            when present, is printed beside the distinction figures.
        humanlike: ``tray_pct`` and ``pad_opposition_pct`` (``evaluate.humanlike``), or None.
    """

    n_grasps: int
    values: dict[str, ValueSummary]
    rates: dict[str, RateSummary]
    diversity: DiversityResult | None = None
    failures: dict[str, int] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    humanlike: dict[str, float] | None = None

    @classmethod
    def from_scores(
        cls,
        scores: Sequence[GraspScore],
        joints: np.ndarray | None = None,
        meta: dict[str, Any] | None = None,
        diversity_k: int = 20,
        diversity_seed: int = 0,
    ) -> Report:
        """Build the report.

        Args:
            scores: one ``GraspScore`` per grasp.
            joints: (N, 21, 3) joints of the same grasps, metres, for the diversity metrics.
            meta: description to carry along.
        """
        values = {
            name: summarise_values([float(getattr(s, f)) for s in scores], unit)
            for name, (f, unit, _) in VALUE_METRICS.items()
        }
        rates = {
            name: summarise_rate([bool(getattr(s, f)) for s in scores])
            for name, (f, _) in RATE_METRICS.items()
        }
        div = None
        if joints is not None and len(joints):
            div = diversity(np.asarray(joints), k=diversity_k, seed=diversity_seed)
        failures: dict[str, int] = {}
        for s in scores:
            for label, reason in (
                ("pybullet", s.displacement_reason),
                ("mujoco", s.six_direction_reason),
            ):
                if reason:
                    key = f"{label}: {reason.split(':')[0]}"
                    failures[key] = failures.get(key, 0) + 1
        return cls(len(scores), values, rates, div, failures, dict(meta or {}))

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        return _nan_to_none(
            {
                "n_grasps": self.n_grasps,
                "values": {k: asdict(v) for k, v in self.values.items()},
                "rates": {k: asdict(v) for k, v in self.rates.items()},
                "diversity": asdict(self.diversity) if self.diversity else None,
                "failures": dict(self.failures),
                "meta": self.meta,
                "humanlike": self.humanlike,
            }
        )

    def to_json(self, indent: int = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Report:
        div = d.get("diversity")
        return cls(
            n_grasps=int(d["n_grasps"]),
            values={k: ValueSummary(**_none_to_nan(v)) for k, v in d["values"].items()},
            rates={k: RateSummary(**_none_to_nan(v)) for k, v in d["rates"].items()},
            diversity=DiversityResult(**{**div, "counts": tuple(div["counts"])}) if div else None,
            failures=dict(d.get("failures", {})),
            meta=dict(d.get("meta", {})),
            humanlike=d.get("humanlike"),
        )

    @classmethod
    def from_json(cls, text: str) -> Report:
        return cls.from_dict(json.loads(text))

    # ------------------------------------------------------------------ markdown
    def headline(self) -> dict[str, float]:
        """The paper's table columns (plus the long horizon), as numbers."""
        v, r = self.values, self.rates
        return {
            "disp_cm": v["displacement_cm"].mean,
            "stable_pct": r["stable"].percent,
            "distinction_pct": r["distinction"].percent,
            "contact_pct": r["contact"].percent,
            "pen_vol_cm3": v["penetration_volume_cm3"].mean,
            "entropy": self.diversity.entropy if self.diversity else math.nan,
            "cluster_size": self.diversity.cluster_size if self.diversity else math.nan,
            "disp_1s_cm": v["displacement_1s_cm"].mean,
            "stable_1s_pct": r["stable_1s"].percent,
        }

    def to_markdown(self, title: str | None = None) -> str:
        def f(x: float, nd: int = 2) -> str:
            return "n/a" if not math.isfinite(x) else f"{x:.{nd}f}"

        h = self.headline()
        note = self.meta.get("distinction_note")
        star = " (*)" if note else ""
        lines = []
        if title:
            lines += [f"# {title}", ""]
        if self.meta:
            lines += [
                ", ".join(
                    f"{k}: {v}" for k, v in self.meta.items() if not isinstance(v, dict | list)
                ),
                "",
            ]
        lines += [
            f"{self.n_grasps} grasps. Columns as in the paper's tables, then the 1 s horizon.",
            "",
            f"| disp. cm | stable % | distinction %{star} | contact % | pen. vol cm^3 | entropy "
            "| cluster "
            "| disp. 1 s cm | stable 1 s % |",
            "|---|---|---|---|---|---|---|---|---|",
            f"| {f(h['disp_cm'])} | {f(h['stable_pct'], 1)} | {f(h['distinction_pct'], 1)} "
            f"| {f(h['contact_pct'], 1)} | {f(h['pen_vol_cm3'])} | {f(h['entropy'])} "
            f"| {f(h['cluster_size'])} | {f(h['disp_1s_cm'])} | {f(h['stable_1s_pct'], 1)} |",
            "",
            "| metric | mean | std | median | n | failed |",
            "|---|---|---|---|---|---|",
        ]
        for name, (_, unit, label) in VALUE_METRICS.items():
            s = self.values[name]
            lines.append(
                f"| {label} ({unit}) | {f(s.mean, 3)} | {f(s.std, 3)} | {f(s.median, 3)} "
                f"| {s.n} | {s.n_failed} |"
            )
        lines += ["", "| rate | % | count | of |", "|---|---|---|---|"]
        for name, (_, label) in RATE_METRICS.items():
            r = self.rates[name]
            mark = star if name in ("six_direction", "distinction") else ""
            lines.append(f"| {label}{mark} | {f(r.percent, 1)} | {r.count} | {r.n} |")
        if note:
            lines += ["", f"(*) {note}"]
        if self.humanlike:
            hl = self.humanlike
            lines += [
                "",
                f"Human-likeness (`evaluate.humanlike`): tray poses {f(hl['tray_pct'], 1)} % "
                f"(palm centroid below the centre of mass, palm facing within 60 deg of up); "
                f"pad opposition {f(hl['pad_opposition_pct'], 1)} % (thumb pad and another finger "
                "pad touching, object normals more than 90 deg apart).",
            ]
        if self.diversity:
            d = self.diversity
            lines += [
                "",
                f"Diversity: entropy {d.entropy:.3f} nats, cluster size {d.cluster_size:.3f} "
                f"(21 joints in cm, whitened, k-means k = {d.k}, {d.n} grasps).",
            ]
        if self.failures:
            lines += ["", "Failed runs (counted as failures, left out of means):"]
            lines += [f"- {k}: {v}" for k, v in sorted(self.failures.items())]
        return "\n".join(lines) + "\n"
