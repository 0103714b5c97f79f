"""Rebuilding a v2 record's object samples and maps, deterministically, with per-process caches.

``record_object(record)`` loads the record's object under its rotation (``load_object`` with the
record's gravity, surface seed and point count: the same seed gives the same points);
``record_maps(record)`` poses the recorded hand and spreads the recorded label contacts onto those
points (``forcegrasp.model.contact.contact_maps``, the maps a v1 sample stored);
``rebuild_sample(record)`` gives the ``LabelledSample`` the trainer takes. The build computes
``maps_hash`` from these same functions, so ``rebuild_sample(..., verify=True)`` catches a rebuild
that drifted (a changed loader, sampler, hand model or spreading rule).

The recorded hand is always posed in float64 (``float64_layer``), whatever the dtype of the layer
given. In float32 the posed vertices carry rounding that depends on the machine (MKL picks its
matrix kernels by CPU: ``MKL_CBWR=COMPATIBLE`` alone changed which of 20 records rebuilt to their
float32 build-time hash, 13 or 10), and the hash's 1e-4 quantisation of the contact likelihood,
a ``1 / d`` of those vertices, turns such rounding into a different hash for about a third of the
records. In float64 that noise is about 1e-12 of a quantisation step.

Caches (per process): the mesh source of each object, the last 64 loaded object-rotations, the
float64 copy of each hand layer. Rebuild records grouped by ``geometry_key`` (``reader`` does) to
hit them.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from forcegrasp.model.data.catalog import check_training_name, mesh_source
from forcegrasp.model.data.records import (
    MAPS_HASH_RULE,
    GraspRecord,
    load_shard,
    maps_hash,
    read_meta,
    read_units,
    save_shard,
)
from forcegrasp.model.data.samples import LabelledSample

if TYPE_CHECKING:  # pragma: no cover
    from forcegrasp.model.objects.types import GraspObject


class RebuildMismatch(ValueError):
    """The maps rebuilt from a record do not match the hash stored at build time."""


@functools.lru_cache(maxsize=64)
def _source(name: str, object_seed: int) -> Any:
    return mesh_source(name, object_seed)


@functools.lru_cache(maxsize=64)
def load_training_object(
    name: str,
    object_seed: int,
    gravity: tuple[float, float, float],
    points_seed: int = 0,
    n_points: int = 2048,
) -> GraspObject:
    """Training object ``name`` (``catalog``) with gravity ``(3,)`` (file frame) turned to -z.

    Cached: the same arguments give the same object (do not modify it).
    """
    from forcegrasp.model.objects import load_object

    check_training_name(name)
    src = _source(name, object_seed)
    if hasattr(src, "copy"):
        src = src.copy()  # a procedural trimesh: keep the cached one untouched
    return load_object(src, gravity=gravity, n_samples=n_points, seed=points_seed, name=name)


def record_object(record: GraspRecord) -> GraspObject:
    """The object of ``record`` under its rotation (cached per process)."""
    g = tuple(float(x) for x in record.gravity)
    return load_training_object(
        record.object, record.object_seed, (g[0], g[1], g[2]), record.points_seed, record.n_points
    )


@functools.lru_cache(maxsize=2)
def _default_layer(name: str | None = None) -> Any:
    import torch

    from forcegrasp.model.hand import HandLayer  # type: ignore[attr-defined]

    return HandLayer.default(dtype=torch.float64)


_FLOAT64_LAYERS: dict[int, tuple[Any, Any]] = {}  # id(layer) -> (layer, its float64 copy)


def float64_layer(layer: Any) -> Any:
    """``layer`` itself if it computes in float64, else a float64 copy of it (cached per layer)."""
    import copy

    import torch

    if getattr(layer, "dtype", torch.float64) == torch.float64:
        return layer
    hit = _FLOAT64_LAYERS.get(id(layer))
    if hit is not None and hit[0] is layer:
        return hit[1]
    if len(_FLOAT64_LAYERS) >= 4:
        _FLOAT64_LAYERS.clear()
    copied = copy.deepcopy(layer).double()
    _FLOAT64_LAYERS[id(layer)] = (layer, copied)
    return copied


def hand_layer_for(record: GraspRecord, layer: Any = None) -> Any:
    """The hand layer to pose ``record``'s hand with (the default layer unless given); its name
    must be the record's ``hand_model``."""
    layer = layer if layer is not None else _default_layer()
    if getattr(layer, "name", record.hand_model) != record.hand_model:
        raise ValueError(
            f"record {record.key} was made with hand model {record.hand_model!r}, "
            f"not {layer.name!r}"
        )
    return layer


def record_hand(record: GraspRecord, layer: Any = None) -> Any:
    """The recorded hand as a ``HandMesh`` in the object's canonical frame, posed in float64 (see
    the module docstring) from the recorded float32 parameters."""
    import torch

    layer = float64_layer(hand_layer_for(record, layer))
    p = {k: torch.as_tensor(v, dtype=torch.float64)[None] for k, v in record.hand_params().items()}
    with torch.no_grad():
        out = layer.posed(p["global_orient"], p["hand_pose"], p["betas"], p["transl"])
    return out.mesh(0)


def record_maps(
    record: GraspRecord, obj: GraspObject | None = None, layer: Any = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``contact (N,)``, ``part (N,)``, ``force (N,)`` newtons of ``record`` on its object samples."""
    from forcegrasp.model.contact import contact_maps

    obj = obj if obj is not None else record_object(record)
    maps = contact_maps(record_hand(record, layer), obj, contacts=record.contacts)
    assert maps.force is not None
    return maps.contact, maps.part, maps.force


def rebuild_sample(record: GraspRecord, verify: bool = False, layer: Any = None) -> LabelledSample:
    """The training sample of ``record``; ``verify`` checks ``maps_hash`` (``RebuildMismatch``)."""
    obj = record_object(record)
    contact, part, force = record_maps(record, obj, layer)
    if verify and maps_hash(contact, part, force) != record.maps_hash:
        raise RebuildMismatch(
            f"record {record.key}: rebuilt maps hash {maps_hash(contact, part, force)}, "
            f"built {record.maps_hash}"
        )
    return LabelledSample(
        points=obj.points.astype(np.float32),
        normals=obj.normals.astype(np.float32),
        contact=contact.astype(np.float32),
        part=part.astype(np.int64),
        force=force.astype(np.float32),
        displacement_m=float(record.displacement_1s_m),
        object=record.object_label,
        geometry_key=record.geometry_key,
    )


def rehash_shard(path: str | Path, when: str = "") -> tuple[int, int]:
    """Recompute every record's ``maps_hash`` of the shard at ``path`` by ``MAPS_HASH_RULE`` and
    rewrite the shard (atomically), unless its ``meta`` already names that rule.

    A migration for shards hashed from a float32 pose. Only the hashes and the ``meta`` change: the
    old rule and ``when`` go under ``meta["maps_hash_rehashed"]``.
    Returns ``(records, hashes changed)``; ``(n, 0)`` for a shard already on the rule.
    """
    path = Path(path)
    meta = read_meta(path)
    if meta.get("maps_hash_rule") == MAPS_HASH_RULE:
        return len(read_units(path)), 0
    records = load_shard(path)
    changed = 0
    for r in records:
        h = maps_hash(*record_maps(r))
        changed += h != r.maps_hash
        r.maps_hash = h
    meta["maps_hash_rehashed"] = {"from_rule": "float32-pose (build time)", "when": when}
    meta["maps_hash_rule"] = MAPS_HASH_RULE
    save_shard(path, records, meta)
    return len(records), changed


def clear_caches() -> None:
    """Drop the per-process caches (objects, mesh sources, float64 layers)."""
    load_training_object.cache_clear()
    _source.cache_clear()
    _FLOAT64_LAYERS.clear()


__all__ = [
    "RebuildMismatch",
    "clear_caches",
    "float64_layer",
    "hand_layer_for",
    "load_training_object",
    "rebuild_sample",
    "record_hand",
    "record_maps",
    "record_object",
    "rehash_shard",
]
