"""Data format v2: one record per labelled grasp, compact enough to keep in the repository.

A record keeps what made the sample, not its 2048-point arrays. Points, normals and the contact,
part and force maps are rebuilt from it on load (``.rebuild``), and ``maps_hash`` (computed at build
time on the maps rebuilt from the stored record) checks that the rebuild gives the same maps.

Fields of :class:`GraspRecord` (frames: *file* = the object's mesh file, metres; *canonical* = the
object as ``load_object(mesh, gravity=gravity, seed=points_seed)`` makes it: centre of mass at the
origin, gravity along -z):

- ``unit``: id of the build unit that made it (object, rotation, synthesis seed); ``index`` in it.
- ``object``: a YCB training name or ``"shape:<k>"``; ``object_seed``: seed family of a procedural
  shape (``catalog.procedural_mesh``), 0 for YCB.
- ``rotation``: index of the gravity direction (``rotations.gravity_direction``);
  ``gravity (3,)``: that unit direction in the file frame, float64 (stored, so a later change of
  the draw cannot change old records).
- ``points_seed``, ``n_points``: the surface sampling of ``load_object``.
- ``hand_model``: name of the hand layer; ``hand (61,)`` float32, MANO-format parameters in the
  canonical frame: ``global_orient (3)`` axis-angle rad, ``hand_pose (45)`` full finger pose (no PCA,
  no mean offset: ``HandLayer.posed``), ``betas (10)``, ``transl (3)`` m.
- ``grasp_type``: the synthesizer's pre-shape; ``synth_seed``: its seed.
- the force label of ``label_grasp`` (gravity 9.81 m/s^2 along canonical -z): contacts
  ``contact_points (J, 3)`` m, ``contact_push (J, 3)`` unit (hand into object), ``contact_force (J,)`` N
  (normal), ``contact_friction (J, 2)`` N, ``contact_part (J,)`` 0..15; ``dampratio``, ``label_step``.
- the labelling displacements of the object's centre of mass in the chosen run:
  ``displacement_35_m`` after 35 steps (35 ms), ``displacement_1s_m`` after 1000 steps (1 s, the
  training weight's d), ``max_displacement_m``; ``stable`` (never past 5 cm).
- ``maps_hash``: ``maps_hash(contact, part, force)`` of the maps rebuilt at build time, by the
  rule a shard's ``meta["maps_hash_rule"]`` names (``MAPS_HASH_RULE``: the hand posed in float64).
  Shards without that key were hashed from a float32 pose, which does not rebuild the same on every
  machine; ``rebuild.rehash_shard`` (``forcegrasp dataset --rehash``) moves them to the rule.

A shard is one compressed ``.npz`` of S records as columns (contacts flattened, with
``n_contacts (S,)``), plus ``meta``: a JSON string with ``format`` (``FORMAT``), the synthesizer and
labelling settings that made it, and when.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "forcegrasp-data/2"
HAND_SIZE = 61  # global_orient 3 + hand_pose 45 + betas 10 + transl 3
_HAND_SLICES = {
    "global_orient": slice(0, 3),
    "hand_pose": slice(3, 48),
    "betas": slice(48, 58),
    "transl": slice(58, 61),
}
# Map quantisation of the hash: 1e-4 in likelihood, 0.1 mN in force, so that bit-level noise of
# float arithmetic on another machine does not change it.
_CONTACT_Q = 1e4
_FORCE_Q = 1e4
# How ``maps_hash`` is computed from a record (``rebuild.record_maps``): the hand posed in float64.
MAPS_HASH_RULE = "float64-pose/1"


POINT_UNIT_M = 1e-5  # contact points are stored as int16 multiples of 10 um (range +-0.327 m)


def _encode_points(x: Any) -> np.ndarray:
    q = np.round(np.asarray(x, dtype=np.float64) / POINT_UNIT_M)
    if q.size and np.abs(q).max() > np.iinfo(np.int16).max:
        raise ValueError("a contact point lies more than 0.327 m from the centre of mass")
    return q.astype(np.int16)


def _decode_points(q: np.ndarray) -> np.ndarray:
    return (q.astype(np.float64) * POINT_UNIT_M).astype(np.float32)


def _f16(x: Any) -> np.ndarray:
    return np.asarray(x, dtype=np.float64).astype(np.float16).astype(np.float32)


def maps_hash(contact: np.ndarray, part: np.ndarray, force: np.ndarray) -> str:
    """16 hex digits of sha256 over the quantised maps ``contact (N,)``, ``part (N,)``, ``force (N,)`` N."""
    h = hashlib.sha256()
    h.update(np.round(np.asarray(contact, np.float64) * _CONTACT_Q).astype("<i4").tobytes())
    h.update(np.asarray(part).astype("<i1").tobytes())
    h.update(np.round(np.asarray(force, np.float64) * _FORCE_Q).astype("<i8").tobytes())
    return h.hexdigest()[:16]


@dataclass
class GraspRecord:
    """One labelled grasp (see the module docstring for every field's frame and unit)."""

    unit: str
    index: int
    object: str
    object_seed: int
    rotation: int
    gravity: np.ndarray
    points_seed: int
    n_points: int
    hand_model: str
    hand: np.ndarray
    grasp_type: str
    synth_seed: int
    contact_points: np.ndarray
    contact_push: np.ndarray
    contact_force: np.ndarray
    contact_friction: np.ndarray
    contact_part: np.ndarray
    dampratio: float
    label_step: int
    displacement_35_m: float
    displacement_1s_m: float
    max_displacement_m: float
    stable: bool
    maps_hash: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for k in _FLOAT32_SCALARS:  # stored as float32: held as the value read back
            setattr(self, k, float(np.float32(getattr(self, k))))
        for k in ("index", "object_seed", "rotation", "points_seed", "n_points", "synth_seed"):
            setattr(self, k, int(getattr(self, k)))
        self.label_step = int(self.label_step)
        self.stable = bool(self.stable)
        self.gravity = np.asarray(self.gravity, dtype=np.float64).reshape(3)
        self.hand = np.asarray(self.hand, dtype=np.float32).reshape(HAND_SIZE)
        j = len(np.asarray(self.contact_force).reshape(-1))
        # Held exactly as stored (see ``_STORED``), so a record built in memory and the same record
        # read back from a shard rebuild the same maps.
        self.contact_points = _decode_points(_encode_points(self.contact_points)).reshape(j, 3)
        self.contact_push = _f16(self.contact_push).reshape(j, 3)
        self.contact_force = np.asarray(self.contact_force, dtype=np.float32).reshape(j)
        self.contact_friction = _f16(self.contact_friction).reshape(j, 2)
        self.contact_part = np.asarray(self.contact_part, dtype=np.int8).reshape(j)

    @property
    def key(self) -> str:
        """Unique id of the record: ``unit#index``."""
        return f"{self.unit}#{self.index}"

    @property
    def object_label(self) -> str:
        """The object as the trainer names it: ``object``, with ``~seed`` for a procedural shape of
        a seed family other than 0 (the validation split keeps each label on one side)."""
        return self.object if self.object_seed == 0 else f"{self.object}~{self.object_seed}"

    @property
    def geometry_key(self) -> str:
        """Identifies the rebuilt points and normals (object, seeds, rotation): records sharing it
        share their object samples, so per-geometry caches (PointNet++ grouping) key on it."""
        g = ",".join(f"{x:.17g}" for x in self.gravity)
        return f"{self.object}~{self.object_seed}|{g}|{self.points_seed}|{self.n_points}"

    def hand_params(self) -> dict[str, np.ndarray]:
        """The MANO-format parameters as float32 arrays (canonical frame)."""
        return {k: self.hand[s].copy() for k, s in _HAND_SLICES.items()}

    @property
    def contacts(self) -> list[tuple[np.ndarray, float, int, np.ndarray]]:
        """The label contacts as ``(point (3,), normal force N, part, push (3,))`` tuples, the form
        ``forcegrasp.model.contact.spread_forces`` takes."""
        return [
            (
                self.contact_points[j].astype(np.float64),
                float(self.contact_force[j]),
                int(self.contact_part[j]),
                self.contact_push[j].astype(np.float64),
            )
            for j in range(len(self.contact_force))
        ]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (floats as lists); ``from_dict`` gives back an equal record."""
        out: dict[str, Any] = {}
        for k in _SCALARS:
            out[k] = getattr(self, k)
        out["stable"] = bool(self.stable)
        out["gravity"] = [float(x) for x in self.gravity]
        out["hand"] = [float(x) for x in self.hand]
        for k in ("contact_points", "contact_push", "contact_force", "contact_friction"):
            out[k] = np.asarray(getattr(self, k), dtype=np.float64).tolist()
        out["contact_part"] = [int(x) for x in self.contact_part]
        out["extra"] = dict(self.extra)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GraspRecord:
        kw = {k: d[k] for k in _SCALARS}
        kw.update({k: d[k] for k in ("gravity", "hand", "stable", *_CONTACT_COLS)})
        return cls(**kw, extra=dict(d.get("extra", {})))


_SCALARS = (
    "unit", "index", "object", "object_seed", "rotation", "points_seed", "n_points", "hand_model",
    "grasp_type", "synth_seed", "dampratio", "label_step", "displacement_35_m",
    "displacement_1s_m", "max_displacement_m", "maps_hash",
)  # fmt: skip
_CONTACT_COLS = (
    "contact_points", "contact_push", "contact_force", "contact_friction", "contact_part",
)  # fmt: skip
_DTYPES: dict[str, Any] = {
    "index": np.int16, "object_seed": np.int32, "rotation": np.int16, "points_seed": np.int32,
    "n_points": np.int32, "synth_seed": np.int32, "dampratio": np.float32, "label_step": np.int16,
    "displacement_35_m": np.float32, "displacement_1s_m": np.float32,
    "max_displacement_m": np.float32,
}  # fmt: skip
_FLOAT32_SCALARS = ("dampratio", "displacement_35_m", "displacement_1s_m", "max_displacement_m")
_STRINGS = ("unit", "object", "hand_model", "grasp_type", "maps_hash")


def save_shard(path: str | Path, records: Sequence[GraspRecord], meta: dict[str, Any]) -> int:
    """Write ``records`` to one compressed ``.npz`` shard (atomically: a temporary file, then a
    rename). Returns the file size in bytes."""
    if not records:
        raise ValueError("no records to save")
    path = Path(path)
    cols: dict[str, Any] = {}
    for k in _SCALARS:
        vals = [getattr(r, k) for r in records]
        cols[k] = np.array(vals, dtype=str if k in _STRINGS else _DTYPES[k])
    cols["stable"] = np.array([bool(r.stable) for r in records])
    cols["gravity"] = np.stack([r.gravity for r in records]).astype(np.float64)
    cols["hand"] = np.stack([r.hand for r in records]).astype(np.float32)
    cols["n_contacts"] = np.array([len(r.contact_force) for r in records], dtype=np.int16)
    for k in _CONTACT_COLS:
        cols[k] = np.concatenate([getattr(r, k) for r in records])
    cols["contact_points"] = _encode_points(cols["contact_points"])
    cols["contact_push"] = cols["contact_push"].astype(np.float16)
    cols["contact_friction"] = cols["contact_friction"].astype(np.float16)
    cols["extra"] = np.array([json.dumps(r.extra, sort_keys=True) for r in records], dtype=str)
    cols["meta"] = np.array(json.dumps({**meta, "format": FORMAT}, sort_keys=True))
    tmp = path.with_name(f".{path.name}.tmp.npz")
    np.savez_compressed(tmp, **cols)
    os.replace(tmp, path)
    return path.stat().st_size


def shard_format(path: str | Path) -> str:
    """``FORMAT`` for a v2 shard, ``"forcegrasp-data/1"`` for the old per-point shards."""
    with np.load(path, allow_pickle=False) as z:
        if "meta" in z.files:
            return str(json.loads(str(z["meta"])).get("format", "unknown"))
        if "points" in z.files:
            return "forcegrasp-data/1"
    return "unknown"


def read_meta(path: str | Path) -> dict[str, Any]:
    with np.load(path, allow_pickle=False) as z:
        return dict(json.loads(str(z["meta"])))


def read_units(path: str | Path) -> list[str]:
    """The ``unit`` column of a v2 shard (reads only that array)."""
    with np.load(path, allow_pickle=False) as z:
        return [str(u) for u in z["unit"]]


def load_shard(path: str | Path) -> list[GraspRecord]:
    """The records of a v2 shard written by ``save_shard``."""
    with np.load(path, allow_pickle=False) as z:
        fmt = json.loads(str(z["meta"])).get("format") if "meta" in z.files else None
        if fmt != FORMAT:
            raise ValueError(
                f"{path}: not a {FORMAT} shard (format {fmt or 'forcegrasp-data/1'}); "
                "v1 shards are read with forcegrasp.model.data.samples.load_samples"
            )
        c = {k: z[k] for k in z.files}
    ends = np.cumsum(c["n_contacts"].astype(np.int64))
    starts = ends - c["n_contacts"]
    out = []
    for i in range(len(c["unit"])):
        a, b = int(starts[i]), int(ends[i])
        kw: dict[str, Any] = {k: c[k][i].item() for k in _SCALARS}
        for k in _STRINGS:
            kw[k] = str(c[k][i])
        kw.update({k: c[k][a:b] for k in _CONTACT_COLS})
        kw["contact_points"] = _decode_points(c["contact_points"][a:b])
        out.append(
            GraspRecord(
                **kw,
                gravity=c["gravity"][i],
                hand=c["hand"][i],
                stable=bool(c["stable"][i]),
                extra=json.loads(str(c["extra"][i])),
            )
        )
    return out


__all__ = [
    "FORMAT",
    "MAPS_HASH_RULE",
    "GraspRecord",
    "load_shard",
    "maps_hash",
    "read_meta",
    "read_units",
    "save_shard",
    "shard_format",
]
