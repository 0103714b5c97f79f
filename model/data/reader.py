"""What the trainer reads: data set folders or shard files in, ``LabelledSample``s out.

v2 shards (``records``) are rebuilt (``rebuild``), grouped by object-rotation so the per-process
caches are hit, optionally in a pool of processes (one shard per task) and optionally checked
against their build-time hashes. v1 shards (``samples``, the first builds' per-point arrays) are
read as they are: they hold no hand and cannot be converted, only rebuilt by a new v2 build.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

from forcegrasp.model.data.records import FORMAT, load_shard, shard_format
from forcegrasp.model.data.samples import LabelledSample, load_samples

V1 = "forcegrasp-data/1"


def shard_files(paths: Iterable[str | Path]) -> list[Path]:
    """``.npz`` shards named, or found (not recursively) in named folders, sorted per folder."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            out += sorted(q for q in p.glob("*.npz") if not q.name.startswith("."))
        elif p.exists():
            out.append(p)
        else:
            raise FileNotFoundError(f"no such shard or folder: {p}")
    return out


def read_shard_samples(path: str | Path, verify: bool = False) -> list[LabelledSample]:
    """The samples of one shard, v1 or v2 (records rebuilt in shard order)."""
    fmt = shard_format(path)
    if fmt == V1:
        return load_samples(path)
    if fmt != FORMAT:
        raise ValueError(f"{path}: unknown shard format {fmt!r}")
    from forcegrasp.model.data.rebuild import rebuild_sample

    records = load_shard(path)
    order = sorted(range(len(records)), key=lambda i: (records[i].geometry_key, i))
    out: list[LabelledSample | None] = [None] * len(records)
    for i in order:
        out[i] = rebuild_sample(records[i], verify=verify)
    return [s for s in out if s is not None]


def _read_packed(args: tuple[str, bool]) -> list[LabelledSample]:
    import torch

    torch.set_num_threads(1)
    return read_shard_samples(args[0], args[1])


def load_training_samples(
    paths: Iterable[str | Path],
    verify: bool = False,
    workers: int = 1,
    log: Callable[[str], None] | None = None,
) -> list[LabelledSample]:
    """Every sample of the shards under ``paths`` (folders or files), in file order."""
    files = shard_files(paths)
    out: list[LabelledSample] = []
    if workers <= 1 or len(files) < 2:
        for f in files:
            out += read_shard_samples(f, verify)
            if log:
                log(f"{f}: {len(out)} samples")
        return out
    import multiprocessing as mp

    ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
    with ctx.Pool(processes=workers) as pool:
        for f, part in zip(
            files, pool.imap(_read_packed, [(str(f), verify) for f in files]), strict=True
        ):
            out += part
            if log:
                log(f"{f}: {len(out)} samples")
    return out


def split_by_object(
    samples: Sequence[LabelledSample], val_fraction: float = 0.1, seed: int = 0
) -> tuple[list[LabelledSample], list[LabelledSample]]:
    """Train / validation split in which no object has samples on both sides.

    Objects are ordered by a seeded hash of their names and the first ones go to validation until
    it holds at least ``val_fraction`` of the samples (at least one object when the fraction is
    > 0 and there are two objects or more).
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError("val_fraction must be in [0, 1)")
    names = sorted({s.object for s in samples})
    if val_fraction == 0.0 or len(names) < 2:
        return list(samples), []

    def rank(name: str) -> str:
        return hashlib.sha256(f"{seed}:{name}".encode()).hexdigest()

    counts: dict[str, int] = {}
    for s in samples:
        counts[s.object] = counts.get(s.object, 0) + 1
    val: set[str] = set()
    taken = 0
    for name in sorted(names, key=rank):
        if taken >= val_fraction * len(samples) or len(val) == len(names) - 1:
            break
        val.add(name)
        taken += counts[name]
    train = [s for s in samples if s.object not in val]
    return train, [s for s in samples if s.object in val]


def geometry_index(samples: Sequence[LabelledSample]) -> np.ndarray:
    """(S,) int: samples with the same ``geometry_key`` (same points) share an index; a sample
    without a key gets its own."""
    ids: dict[str, int] = {}
    out = np.empty(len(samples), dtype=np.int64)
    for i, s in enumerate(samples):
        key = s.geometry_key or f"#{i}"
        out[i] = ids.setdefault(key, len(ids))
    return out


__all__ = [
    "V1",
    "geometry_index",
    "load_training_samples",
    "read_shard_samples",
    "shard_files",
    "split_by_object",
]
