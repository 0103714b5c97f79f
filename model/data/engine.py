"""Running build units on this machine: in this process or a pool of worker processes.

``run_units`` builds the units not yet done in a ``DatasetFolder``, stages each one as it finishes
(fsync'ed, so a kill loses at most the units in progress), packs the staged records into a shard
every ``pack_every`` records and at the end, and reports one progress line per unit (count, rate,
time left) so a run under ``nohup`` can be followed with ``tail -f``. The queue variant
(``forcegrasp.service.dataset_queue``) feeds the same folder from ``forcegrasp worker`` processes.
"""

from __future__ import annotations

import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from forcegrasp.model.data.folder import DatasetFolder
from forcegrasp.model.data.units import UnitSpec


@dataclass
class BuildReport:
    """What a build run did. ``cpu_s``: CPU seconds spent building the units (summed over the
    units, wherever they ran: each unit measures its own process time)."""

    planned: int
    skipped: int
    built: int = 0
    failed: int = 0
    records: int = 0
    wall_s: float = 0.0
    cpu_s: float = 0.0
    shards: list[str] = field(default_factory=list)
    errors: dict[str, str] = field(default_factory=dict)

    @property
    def records_per_core_hour(self) -> float | None:
        return self.records / (self.cpu_s / 3600.0) if self.cpu_s > 0 else None


def build_one(spec: dict[str, Any]) -> dict[str, Any]:
    """Build one unit; a failure comes back as ``{"id", "ok": False, "error"}``, never raised."""
    from forcegrasp.model.data.units import build_unit_json

    uid = UnitSpec.from_dict(spec).id
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        out = build_unit_json(spec)
        return {"id": uid, "ok": True, **out, "cpu_s": round(time.process_time() - c0, 3)}
    except Exception as exc:  # one bad unit must not stop the build
        tb = traceback.format_exc(limit=3)
        return {
            "id": uid,
            "ok": False,
            "error": f"{type(exc).__name__}: {exc}",
            "trace": tb[-2000:],
            "seconds": round(time.perf_counter() - t0, 3),
            "cpu_s": round(time.process_time() - c0, 3),
        }


def _init_worker(nice: int) -> None:
    import os

    if nice:
        os.nice(nice)
    import torch

    torch.set_num_threads(1)


def _results(specs: list[dict[str, Any]], workers: int, nice: int) -> Iterator[dict[str, Any]]:
    if workers <= 1:
        _init_worker(0)  # this process: already niced by the caller if asked
        for s in specs:
            yield build_one(s)
        return
    import multiprocessing as mp

    # forkserver, as the labelling batch: workers fork from a clean single-threaded server.
    ctx: Any = mp.get_context(
        "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    )
    if ctx.get_start_method() == "forkserver":
        ctx.set_forkserver_preload(["forcegrasp.model.data.units", "forcegrasp.model.objects"])
    with ctx.Pool(processes=workers, initializer=_init_worker, initargs=(nice,)) as pool:
        yield from pool.imap_unordered(build_one, specs, chunksize=1)


def log_line(msg: str) -> None:
    stamp = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())
    print(f"{stamp} {msg}", file=sys.stderr, flush=True)


def run_units(
    units: Sequence[UnitSpec],
    folder: DatasetFolder,
    workers: int = 1,
    pack_every: int = 256,
    limit: int | None = None,
    nice: int = 0,
    log: Callable[[str], None] | None = log_line,
    results: Callable[[list[dict[str, Any]]], Iterator[dict[str, Any]]] | None = None,
) -> BuildReport:
    """Build the units of ``units`` not done in ``folder``; see the module docstring.

    Args:
        workers: processes (1: this one). ``nice``: niceness added in each worker process.
        pack_every: pack staged records into a shard once at least this many are staged.
        limit: build at most this many pending units, then stop (resumable).
        results: where the unit results come from (default: this machine's pool); the queue
            driver passes its own.
    """
    t0 = time.perf_counter()
    done = folder.done_units()
    pending = [u for u in units if u.id not in done]
    report = BuildReport(planned=len(units), skipped=len(units) - len(pending))
    if limit is not None:
        pending = pending[: max(0, limit)]
    if log:
        log(
            f"dataset {folder.path}: {len(units)} units planned, {report.skipped} done already, "
            f"building {len(pending)} with {workers} worker(s)"
        )
    specs = [u.to_dict() for u in pending]
    source = results(specs) if results is not None else _results(specs, workers, nice)
    staged = folder.staged_records()
    for i, res in enumerate(source, start=1):
        # Opened per result: ``pack`` replaces the staging file, so no descriptor may outlive it.
        with folder.writer() as writer:
            writer.write(res)
        folder.log_unit(res)
        report.cpu_s += float(res.get("cpu_s") or 0.0)
        if res.get("ok"):
            report.built += 1
            n = len(res.get("records", []))
            report.records += n
            staged += n
        else:
            report.failed += 1
            report.errors[str(res["id"])] = str(res.get("error"))
        if log:
            log(_progress_line(i, len(pending), res, report, time.perf_counter() - t0))
        if staged >= pack_every:
            report.shards += [str(p) for p in folder.pack().shards]
            staged = 0
    if folder.staged_records():
        report.shards += [str(p) for p in folder.pack().shards]
    report.wall_s = time.perf_counter() - t0
    if log:
        rate = report.records_per_core_hour
        log(
            f"done: {report.built} units ({report.records} samples) built, {report.failed} failed, "
            f"{report.skipped} already there; {report.wall_s:.0f} s wall, {report.cpu_s:.0f} CPU s"
            + (f", {rate:.0f} samples per core-hour" if rate else "")
        )
    return report


def _progress_line(i: int, total: int, res: dict[str, Any], rep: BuildReport, wall: float) -> str:
    what = (
        f"{len(res.get('records', []))} samples in {res.get('seconds', 0):.0f} s"
        if res.get("ok")
        else f"FAILED ({res.get('error')})"
    )
    per_h = rep.records / wall * 3600 if wall > 0 else 0.0
    per_core_h = rep.records_per_core_hour or 0.0
    eta = wall / i * (total - i)
    return (
        f"[{i}/{total}] {res['id']}: {what}; {rep.records} samples so far, "
        f"{per_h:.0f}/h wall, {per_core_h:.0f}/core-hour (CPU), {eta / 60:.0f} min left"
    )


__all__ = ["BuildReport", "build_one", "log_line", "run_units"]
