"""``forcegrasp dataset``: build generator training data, format v2 (synthesize, force-label, record).

Every training object (procedural shapes and the YCB training objects of objects.md; benchmark and
blind-test objects are refused) under ``--rotations`` seeded gravity directions, ``--grasps`` grasps
each. Resumable: finished units are staged in ``<out>/staging.jsonl`` and packed into
``<out>/shard-NNNNN.npz``; a second run skips what is done. Progress is one log line per unit on
stderr (runs under ``nohup``). ``--workers N`` builds in N processes here; ``--queue`` puts the units
on the service queue instead (``FORCEGRASP_REDIS_URL``: Redis, ``forcegrasp worker`` on any machine).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="data set folder (shards + staging)")
    p.add_argument("--shapes", type=int, default=240, help="procedural shapes (default 240)")
    p.add_argument("--first-shape", type=int, default=0, help="id of the first shape (default 0)")
    p.add_argument("--no-ycb", action="store_true", help="leave out the YCB training objects")
    p.add_argument("--objects", nargs="*", help="explicit object names (shape:K or YCB names)")
    p.add_argument("--rotations", type=int, default=16, help="gravity directions per object")
    p.add_argument("--first-rotation", type=int, default=0)
    p.add_argument(
        "--grasps", "--grasps-per-object", dest="grasps", type=int, default=4,
        help="grasps per object-rotation (default 4)",
    )  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="synthesis seed")
    p.add_argument("--rotation-seed", type=int, default=0)
    p.add_argument("--object-seed", type=int, default=0, help="seed family of procedural shapes")
    p.add_argument("--synth", nargs="*", default=[], metavar="KEY=VALUE", help="SynthConfig fields")
    p.add_argument(
        "--search", nargs="*", default=[], metavar="KEY=VALUE", help="SearchConfig fields"
    )
    p.add_argument("--workers", type=int, default=1, help="processes on this machine (default 1)")
    p.add_argument("--queue", action="store_true", help="run the units on the service queue")
    p.add_argument("--limit", type=int, default=None, help="build at most this many units")
    p.add_argument("--pack-every", type=int, default=256, help="records per packed shard")
    p.add_argument("--nice", type=int, default=0, help="niceness to add to this run")
    p.add_argument("--plan", action="store_true", help="print what would be built and exit")
    p.add_argument("--summary", action="store_true", help="print the folder's counts and exit")
    p.add_argument(
        "--verify", type=int, default=0, metavar="N",
        help="rebuild N records (spread over the shards) and check their map hashes, then exit",
    )  # fmt: skip
    p.add_argument(
        "--rehash", action="store_true",
        help="recompute the map hash of every packed record hashed by an older rule (a float32 "
        "pose), rewrite those shards, then exit",
    )  # fmt: skip


def _overrides(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"expected KEY=VALUE, got {item!r}")
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    return out


def run(args: argparse.Namespace) -> int:
    from forcegrasp.model.data.catalog import default_object_names
    from forcegrasp.model.data.engine import log_line, run_units
    from forcegrasp.model.data.folder import DatasetFolder
    from forcegrasp.model.data.units import plan_units

    folder = DatasetFolder(args.out)
    if args.summary:
        print(json.dumps(folder.summary(), indent=2))
        return 0
    if args.verify:
        return _verify(folder, args.verify)
    if args.rehash:
        return _rehash(folder)
    names = args.objects or default_object_names(args.shapes, not args.no_ycb, args.first_shape)
    try:
        units = plan_units(
            names, args.rotations, args.grasps, first_rotation=args.first_rotation,
            object_seed=args.object_seed, rotation_seed=args.rotation_seed, synth_seed=args.seed,
            synth=_overrides(args.synth), search=_overrides(args.search),
        )  # fmt: skip
    except (ValueError, TypeError) as exc:
        print(f"forcegrasp dataset: {exc}", file=sys.stderr)
        return 1
    if args.plan:
        done = folder.done_units() if args.out.exists() else set()
        todo = sum(u.id not in done for u in units)
        print(
            f"{len(names)} objects x {args.rotations} rotations x {args.grasps} grasps: "
            f"{len(units)} units ({len(units) * args.grasps} samples), {todo} to build"
        )
        return 0
    if args.nice:
        os.nice(args.nice)
    results = None
    if args.queue:
        from forcegrasp.service.dataset_queue import queue_results
        from forcegrasp.service.settings import Settings

        settings = Settings.from_env()
        log_line(f"queue: {settings.backend} ({settings.queue_name}); run `forcegrasp worker`")

        def results(specs: list[dict[str, Any]]) -> Any:
            return queue_results(specs, folder.path, settings, log=log_line)

    report = run_units(
        units, folder, workers=args.workers, pack_every=args.pack_every, limit=args.limit,
        nice=0, results=results,
    )  # fmt: skip
    rate = report.records_per_core_hour
    print(
        json.dumps(
            {
                "units_built": report.built,
                "units_failed": report.failed,
                "units_already_there": report.skipped,
                "samples_built": report.records,
                "wall_s": round(report.wall_s, 1),
                "cpu_s": round(report.cpu_s, 1),
                "samples_per_core_hour": round(rate, 1) if rate else None,
                "shards_written": report.shards,
            },
            indent=2,
        )
    )
    return 1 if report.failed else 0


def _rehash(folder: Any) -> int:
    import datetime

    from forcegrasp.model.data.engine import log_line
    from forcegrasp.model.data.rebuild import rehash_shard

    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    shards = folder.shards()
    total = changed = 0
    for i, s in enumerate(shards):
        n, c = rehash_shard(s, when)
        total, changed = total + n, changed + c
        log_line(f"[{i + 1}/{len(shards)}] {s.name}: {n} records, {c} hashes changed")
    print(f"{total} records in {len(shards)} shards; {changed} hashes changed")
    return 0


def _verify(folder: Any, n: int) -> int:
    from forcegrasp.model.data.rebuild import RebuildMismatch, rebuild_sample

    records = list(folder.records())
    if not records:
        print(f"no packed records in {folder.path}", file=sys.stderr)
        return 2
    step = max(1, len(records) // n)
    picked = records[::step][:n]
    bad = 0
    for r in picked:
        try:
            rebuild_sample(r, verify=True)
        except RebuildMismatch as exc:
            bad += 1
            print(str(exc), file=sys.stderr)
    print(f"{len(picked) - bad} of {len(picked)} records rebuilt with their build-time map hash")
    return 1 if bad else 0
