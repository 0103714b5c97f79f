"""Helpers the benchmark scripts share (imported as ``_common``: run the scripts as
``python benchmarks/bench_<area>.py``, which puts this folder on ``sys.path``)."""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path


def median_time(fn: Callable[[], object], repeats: int, warmup: int = 0) -> float:
    """Median wall-clock seconds (``time.perf_counter``) of ``repeats`` calls of ``fn``, after
    ``warmup`` untimed calls (imports, caches, allocator)."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def parse_shard(spec: str) -> tuple[int, int]:
    """``"i/n"`` -> ``(i, n)``: a trial's share of the object rotations (``k % n == i``)."""
    i, n = (int(x) for x in spec.split("/"))
    return i, n


def done_object_rotations(out: Path) -> set[tuple[str, int]]:
    """The ``(object, rot)`` pairs a resumable trial already wrote to the JSON-lines file ``out``
    (empty when it does not exist yet)."""
    if not out.exists():
        return set()
    return {(r["object"], r["rot"]) for r in map(json.loads, out.read_text().splitlines())}
