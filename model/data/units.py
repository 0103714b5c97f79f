"""Build units: one training object under one rotation, ``grasps`` synthesized and force-labelled.

A unit is the smallest piece of a build that is done or not done: ``UnitSpec`` names it (as JSON it
travels to a process pool or a queue worker), ``build_unit`` makes its records. For each unit:

1. the object with the unit's gravity direction turned to -z (``rebuild.load_training_object``);
2. ``grasps`` grasps from the physics-only synthesizer, through its public function
   (``forcegrasp.model.optimize.synthesize``; all of a unit's candidates are optimised in batches);
3. each grasp, posed from the parameters exactly as stored, labelled by ``label_grasp`` (gravity
   9.81 m/s^2 along canonical -z, the authors' search unless ``search`` overrides it);
4. its maps rebuilt from the record (``rebuild.record_maps``) and hashed into ``maps_hash``.

``plan_units`` lays out a build: every object under ``rotations`` seeded directions, rotation-major
(all objects at rotation 0, then 1, ...) so that a build stopped early is balanced over objects.
"""

from __future__ import annotations

import dataclasses
import functools
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcegrasp.model.data.catalog import check_training_name
from forcegrasp.model.data.records import GraspRecord
from forcegrasp.model.data.rotations import gravity_direction

STANDARD_GRAVITY_MPS2 = 9.81
MAX_GRASPS_PER_UNIT = 64


@dataclass(frozen=True)
class UnitSpec:
    """One build unit. ``synth`` / ``search``: overrides of ``SynthConfig`` / ``SearchConfig``
    fields (empty: the defaults of the code that runs it)."""

    object: str
    rotation: int
    grasps: int = 4
    object_seed: int = 0
    rotation_seed: int = 0
    synth_seed: int = 0
    points_seed: int = 0
    n_points: int = 2048
    synth: dict[str, Any] = field(default_factory=dict, hash=False)
    search: dict[str, Any] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        check_training_name(self.object)
        for k in ("rotation", "object_seed", "rotation_seed", "synth_seed", "points_seed"):
            v = getattr(self, k)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise ValueError(f"{k} must be an integer >= 0, got {v!r}")
        if not 1 <= self.grasps <= MAX_GRASPS_PER_UNIT:
            raise ValueError(f"grasps must be 1..{MAX_GRASPS_PER_UNIT}, got {self.grasps}")
        if self.n_points < 64:
            raise ValueError("n_points must be >= 64")
        _check_overrides("synth", self.synth, _synth_fields())
        _check_overrides("search", self.search, _search_fields())

    @property
    def id(self) -> str:
        """``<object>~<object seed>/r<rotation seed>.<rotation>/s<synth seed>``: done once per build."""
        return (
            f"{self.object}~{self.object_seed}/r{self.rotation_seed}.{self.rotation}"
            f"/s{self.synth_seed}"
        )

    @property
    def gravity(self) -> np.ndarray:
        """(3,) unit gravity direction in the object's file frame."""
        return gravity_direction(self.object, self.rotation, self.rotation_seed)

    @property
    def seed(self) -> int:
        """The seed given to the synthesizer: one stream per (object, rotation, synth seed)."""
        key = zlib.crc32(f"{self.object}~{self.object_seed}".encode())
        ss = np.random.SeedSequence([self.synth_seed, key, self.rotation, self.rotation_seed])
        return int(ss.generate_state(1)[0] & 0x7FFFFFFF)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> UnitSpec:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown unit fields: {sorted(unknown)}")
        kw: dict[str, Any] = {k: (dict(v) if k in ("synth", "search") else v) for k, v in d.items()}
        return cls(**kw)


def _synth_fields() -> set[str]:
    from forcegrasp.model.optimize.config import SynthConfig

    return {f.name for f in dataclasses.fields(SynthConfig)}


def _search_fields() -> set[str]:
    from forcegrasp.model.labelling.types import SearchConfig

    return {f.name for f in dataclasses.fields(SearchConfig)}


def _check_overrides(what: str, given: dict[str, Any], known: set[str]) -> None:
    bad = set(given) - known
    if bad:
        raise ValueError(f"unknown {what} settings: {sorted(bad)}")


def plan_units(
    objects: Sequence[str],
    rotations: int,
    grasps: int = 4,
    *,
    first_rotation: int = 0,
    object_seed: int = 0,
    rotation_seed: int = 0,
    synth_seed: int = 0,
    synth: dict[str, Any] | None = None,
    search: dict[str, Any] | None = None,
) -> list[UnitSpec]:
    """Units for every object under rotations ``first_rotation .. first_rotation + rotations - 1``,
    rotation-major. Raises ``ValueError`` on any object that may not be trained on."""
    for name in objects:
        check_training_name(name)
    return [
        UnitSpec(
            name,
            r,
            grasps,
            object_seed,
            rotation_seed,
            synth_seed,
            synth=dict(synth or {}),
            search=dict(search or {}),
        )  # fmt: skip
        for r in range(first_rotation, first_rotation + rotations)
        for name in objects
    ]


def settings_used(spec: UnitSpec) -> dict[str, Any]:
    """The synthesizer and labelling settings a unit runs with (for a shard's ``meta``)."""
    from forcegrasp.model.data.records import MAPS_HASH_RULE
    from forcegrasp.model.labelling.types import SearchConfig
    from forcegrasp.model.optimize.config import SynthConfig

    synth = dataclasses.asdict(SynthConfig(**spec.synth))
    return {
        "synthesizer": "forcegrasp.model.optimize.synthesize (physics)",
        "synth_config": synth,
        "search_config": SearchConfig(**spec.search).to_dict(),
        "grasps_per_unit": spec.grasps,
        "code_version": _code_version(),
        "maps_hash_rule": MAPS_HASH_RULE,
    }


@functools.lru_cache(maxsize=1)
def _code_version() -> str:
    """The package version and, when run from a git checkout, the commit checked out when this
    process first asked (the code it runs, even if the checkout moves on later)."""
    import subprocess
    from pathlib import Path

    from forcegrasp import __version__

    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True,
            timeout=5, check=False,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        sha = ""
    return f"{__version__}+{sha}" if sha else str(__version__)


def build_unit(
    spec: UnitSpec,
    layer: Any = None,
    progress: Callable[[float], None] | None = None,
    timings: dict[str, float] | None = None,
) -> list[GraspRecord]:
    """Synthesize, label and record the grasps of one unit (see the module docstring).

    ``timings``, when given, receives the CPU seconds of the synthesis, the labelling and the map
    rebuild+hash (``synth_cpu_s``, ``label_cpu_s``, ``maps_cpu_s``).
    """
    import time

    import torch

    from forcegrasp.model.data.rebuild import load_training_object, record_hand, record_maps
    from forcegrasp.model.data.records import maps_hash
    from forcegrasp.model.labelling.label import label_grasp
    from forcegrasp.model.labelling.types import SearchConfig
    from forcegrasp.model.optimize.config import SynthConfig
    from forcegrasp.model.optimize.synthesize import synthesize

    g = spec.gravity
    obj = load_training_object(
        spec.object, spec.object_seed, (float(g[0]), float(g[1]), float(g[2])), spec.points_seed,
        spec.n_points,
    )  # fmt: skip
    if layer is None:
        from forcegrasp.model.hand import HandLayer  # type: ignore[attr-defined]

        layer = HandLayer.default()
    search = SearchConfig(**spec.search)
    c0 = time.process_time()
    res = synthesize(
        obj, spec.grasps, (0.0, 0.0, -1.0), spec.seed, SynthConfig(**spec.synth),
        layer=layer, progress=(lambda f: progress(0.5 * f)) if progress is not None else False,
    )  # fmt: skip
    if timings is not None:
        timings["synth_cpu_s"] = time.process_time() - c0
    c0 = time.process_time()
    if progress is not None:
        progress(0.5)
    h = res.hand
    hands = torch.cat([h.global_orient, h.hand_pose, h.betas, h.transl], dim=1).detach()
    out: list[GraspRecord] = []
    for i, grasp in enumerate(res):
        rec = _record(spec, i, str(layer.name), hands[i].numpy(), grasp.grasp_type)
        label = label_grasp(
            record_hand(rec, layer), obj, (0.0, 0.0, -STANDARD_GRAVITY_MPS2), search, layer=layer
        )
        c1 = time.process_time()
        a = label.arrays()
        rec = dataclasses.replace(
            rec,
            contact_points=a["points"],
            contact_push=a["frames"][:, 0] if len(a["frames"]) else np.zeros((0, 3)),
            contact_force=a["normal_force"],
            contact_friction=a["friction"],
            contact_part=a["part"],
            dampratio=float(label.params.get("dampratio", float("nan"))),
            label_step=int(label.label_step),
            displacement_35_m=float(label.params.get("displacement_35_steps_m", float("nan"))),
            displacement_1s_m=float(label.displacement_m),
            max_displacement_m=float(label.params.get("max_displacement_m", float("nan"))),
            stable=bool(label.stable),
        )
        rec.maps_hash = maps_hash(*record_maps(rec, obj, layer))
        out.append(rec)
        if timings is not None:
            timings["label_cpu_s"] = timings.get("label_cpu_s", 0.0) + (c1 - c0)
            timings["maps_cpu_s"] = timings.get("maps_cpu_s", 0.0) + (time.process_time() - c1)
        c0 = time.process_time()
        if progress is not None:
            progress(0.5 + 0.5 * (i + 1) / len(res))
    return out


def _record(spec: UnitSpec, index: int, hand_model: str, hand: np.ndarray, grasp_type: str):
    """A record with the hand and no label yet."""
    z3 = np.zeros((0, 3))
    return GraspRecord(
        unit=spec.id, index=index, object=spec.object, object_seed=spec.object_seed,
        rotation=spec.rotation, gravity=spec.gravity, points_seed=spec.points_seed,
        n_points=spec.n_points, hand_model=hand_model, hand=hand, grasp_type=grasp_type,
        synth_seed=spec.seed, contact_points=z3, contact_push=z3, contact_force=np.zeros(0),
        contact_friction=np.zeros((0, 2)), contact_part=np.zeros(0), dampratio=float("nan"),
        label_step=0, displacement_35_m=float("nan"), displacement_1s_m=float("nan"),
        max_displacement_m=float("nan"), stable=False,
    )  # fmt: skip


def build_unit_json(spec: dict[str, Any], progress: Callable[[float], None] | None = None):
    """``build_unit`` from and to JSON-ready dicts (what a queue job or a pool worker exchanges):
    ``{"unit": id, "records": [...], "meta": settings_used, "seconds": s}``."""
    import time

    t0 = time.perf_counter()
    u = UnitSpec.from_dict(spec)
    timings: dict[str, float] = {}
    recs = build_unit(u, progress=progress, timings=timings)
    return {
        "unit": u.id,
        "records": [r.to_dict() for r in recs],
        "meta": settings_used(u),
        "seconds": round(time.perf_counter() - t0, 3),
        "timings": {k: round(v, 3) for k, v in timings.items()},
    }


__all__ = [
    "STANDARD_GRAVITY_MPS2",
    "UnitSpec",
    "build_unit",
    "build_unit_json",
    "plan_units",
    "settings_used",
]
