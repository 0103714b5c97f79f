"""A dataset folder: packed v2 shards plus a staging file of finished units, so nothing is lost.

Layout of ``<folder>``:

- ``shard-00000.npz``, ``shard-00001.npz``, ...: packed records (``records.save_shard``), never
  rewritten once written (a later build adds new shards, which keeps git history small);
- ``units.jsonl``: one short line per unit run (id, ok, seconds, CPU seconds and their split into
  synthesis, labelling and maps, samples): the build's own timing record, never read back;
- ``staging.jsonl``: one JSON line per finished unit (``{"id", "ok", "records", "meta", ...}``, or
  ``"ok": false`` with ``"error"``), appended and fsync'ed a whole line at a time, as the labelling
  batch writes its results (``labelling.batch.ResultWriter``).

``pack`` moves the staged records into a new shard (one per distinct ``meta``), then empties the
staging file; a unit already in a shard is never packed twice, so a kill at any point loses at most
the unit being built. ``done_units`` (shards + staged successes) is what a resumed build skips.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from forcegrasp.model.data.records import GraspRecord, load_shard, read_units, save_shard

STAGING = "staging.jsonl"
UNITS_LOG = "units.jsonl"
SHARD_GLOB = "shard-*.npz"


@dataclass
class PackResult:
    shards: list[Path]
    records: int
    bytes: int


class DatasetFolder:
    """The shards and staging file of one data set folder (created on first write)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    @property
    def staging_path(self) -> Path:
        return self.path / STAGING

    def shards(self) -> list[Path]:
        return sorted(self.path.glob(SHARD_GLOB))

    def shard_units(self) -> set[str]:
        return {u for s in self.shards() for u in read_units(s)}

    def staged(self, repair: bool = True) -> list[dict[str, Any]]:
        """The complete lines of the staging file. ``repair``: cut off a partial last line (left by
        a kill; only the build that owns the folder may do this). ``repair=False`` only reads, and
        skips such a line: safe while another process is appending to the file."""
        p = self.staging_path
        if not p.exists():
            return []
        if repair:
            from forcegrasp.model.labelling.batch import done_ids

            done_ids(p)  # truncates a trailing partial line
        text = p.read_text(encoding="utf-8")
        lines = text.splitlines()
        if not repair and text and not text.endswith("\n"):
            lines = lines[:-1]  # being written right now
        out = []
        for line in lines:
            try:
                d = json.loads(line)
            except ValueError:
                continue  # a garbled line: its unit is built again
            if isinstance(d, dict) and "id" in d:
                out.append(d)
        return out

    def done_units(self) -> set[str]:
        """Units finished: in a shard, or staged successfully."""
        return self.shard_units() | {str(d["id"]) for d in self.staged() if d.get("ok")}

    def failed_units(self) -> dict[str, str]:
        """Staged failures not since done: unit id -> error."""
        done = self.done_units()
        return {
            str(d["id"]): str(d.get("error"))
            for d in self.staged()
            if not d.get("ok") and d["id"] not in done
        }

    def writer(self) -> Any:
        from forcegrasp.model.labelling.batch import ResultWriter

        self.path.mkdir(parents=True, exist_ok=True)
        return ResultWriter(self.staging_path)

    def log_unit(self, res: dict[str, Any]) -> None:
        """Append the timing line of one unit result to ``units.jsonl``."""
        line = {k: res.get(k) for k in ("id", "ok", "seconds", "cpu_s", "timings", "error")}
        line["samples"] = len(res.get("records", []))
        self.path.mkdir(parents=True, exist_ok=True)
        with open(self.path / UNITS_LOG, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(line, separators=(",", ":")) + "\n")

    def staged_records(self, repair: bool = True) -> int:
        return sum(len(d.get("records", [])) for d in self.staged(repair) if d.get("ok"))

    def pack(self) -> PackResult:
        """Staged records -> new shard(s); then the staging file keeps only unresolved failures."""
        staged = self.staged()
        in_shards = self.shard_units()
        groups: dict[str, list[GraspRecord]] = {}
        metas: dict[str, dict[str, Any]] = {}
        seen: set[str] = set()
        for d in staged:
            uid = str(d["id"])
            if not d.get("ok") or uid in in_shards or uid in seen:
                continue
            seen.add(uid)
            meta = dict(d.get("meta") or {})
            key = json.dumps(meta, sort_keys=True)
            metas[key] = meta
            groups.setdefault(key, []).extend(GraspRecord.from_dict(r) for r in d["records"])
        written: list[Path] = []
        size = n = 0
        for key, recs in groups.items():
            if not recs:
                continue
            path = self._next_shard()
            size += save_shard(path, recs, metas[key])
            n += len(recs)
            written.append(path)
        failures = [d for d in staged if not d.get("ok") and str(d["id"]) not in seen | in_shards]
        self._rewrite_staging(failures)
        return PackResult(written, n, size)

    def _next_shard(self) -> Path:
        self.path.mkdir(parents=True, exist_ok=True)
        taken = [int(p.stem.split("-")[1]) for p in self.shards() if p.stem.split("-")[1].isdigit()]
        return self.path / f"shard-{(max(taken) + 1) if taken else 0:05d}.npz"

    def _rewrite_staging(self, lines: list[dict[str, Any]]) -> None:
        p = self.staging_path
        if not lines:
            p.unlink(missing_ok=True)
            return
        tmp = p.with_name(f".{p.name}.tmp")
        with open(tmp, "w", encoding="utf-8") as fh:
            for d in lines:
                fh.write(json.dumps(d, separators=(",", ":")) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)

    def records(self) -> Iterator[GraspRecord]:
        """Every packed record, shard by shard (staged ones are not included until packed)."""
        for s in self.shards():
            yield from load_shard(s)

    def summary(self) -> dict[str, Any]:
        """Counts of the packed records: total, per object, objects, rotations, units, bytes.
        Read only: safe on a folder that a build is writing."""
        per_object: dict[str, int] = {}
        rotations: set[tuple[str, int, int]] = set()
        units: set[str] = set()
        stable = 0
        types: dict[str, int] = {}
        for r in self.records():
            name = r.object_label
            per_object[name] = per_object.get(name, 0) + 1
            rotations.add((name, r.rotation, int(r.unit.split("/r")[1].split(".")[0])))
            units.add(r.unit)
            stable += int(r.stable)
            types[r.grasp_type] = types.get(r.grasp_type, 0) + 1
        n = sum(per_object.values())
        size = sum(s.stat().st_size for s in self.shards())
        return {
            "records": n,
            "objects": len(per_object),
            "ycb_objects": sum(1 for k in per_object if not k.startswith("shape:")),
            "procedural_shapes": sum(1 for k in per_object if k.startswith("shape:")),
            "object_rotations": len(rotations),
            "units": len(units),
            "stable": stable,
            "grasp_types": dict(sorted(types.items())),
            "shards": len(self.shards()),
            "bytes": size,
            "bytes_per_record": round(size / n, 1) if n else None,
            "staged_records": self.staged_records(repair=False),
            "per_object": dict(sorted(per_object.items())),
        }


__all__ = ["DatasetFolder", "PackResult", "SHARD_GLOB", "STAGING", "UNITS_LOG"]
