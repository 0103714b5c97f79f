"""Labelling a dataset file, in parallel, resumably.

Input: JSON Lines, one grasp per line::

    {"id": "grab-000017",                     # unique, required
     "object": "meshes/mug.stl",              # mesh path; relative paths are relative to the input file
     "hand": {"global_orient": [3 floats], "hand_pose": [45 floats], "betas": [10 floats],
              "transl": [3 floats], "model": "anny-open-right"},   # MANO format, radians, metres
     "hand_frame": "caller",                  # optional: "caller" (default) or "canonical"
     "gravity": [0, 0, -1],                   # optional: direction in the mesh file's frame
     "units": "auto"}                         # optional: "auto", "m" or "mm" (the mesh file's units)

Instead of ``hand``, a record may give the posed hand itself (from another hand model, or crafted):
``"hand_mesh": {"vertices": [[x, y, z], ...] (metres), "parts": [part id per vertex, 0..15]}``, in
the frame named by ``hand_frame``.

``hand_frame = "caller"``: the hand parameters are in the frame of the mesh file, in metres (the wire
convention of ``forcegrasp.api``: for a mesh in millimetres, multiply its coordinates by 0.001); they
are moved into the object's canonical frame (centre of mass at the origin, gravity along -z) with
``HandLayer.transform_params``. ``"canonical"``: they already are in the canonical frame that
``load_object(mesh, gravity=...)`` makes. Gravity has the standard magnitude 9.81 m/s^2 along the
given direction (the canonical -z).

Output: JSON Lines, one result per finished grasp, appended and fsync'ed one whole line at a time::

    {"id": ..., "ok": true, "object": ..., "label": ForceLabel.to_dict(), "seconds": ...}
    {"id": ..., "ok": false, "object": ..., "error": "ValueError: ...", "seconds": ...}

Resuming: ids already in the output (labelled or failed) are skipped; a trailing partial line left
by a kill is cut off first, so nothing is lost or duplicated.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from forcegrasp.model.labelling.types import SearchConfig

STANDARD_GRAVITY = 9.81  # m/s^2
HAND_FRAMES = ("caller", "canonical")


@dataclass
class BatchSummary:
    """What a batch run did: counts of samples."""

    total: int
    skipped: int
    labelled: int
    failed: int
    seconds: float


def read_records(path: Path) -> list[dict[str, Any]]:
    """Parse the input JSON Lines. A malformed line becomes a record carrying its ``_error``.

    Raises:
        ValueError: duplicate ids (the output would be ambiguous).
    """
    records: list[dict[str, Any]] = []
    seen: dict[str, int] = {}
    with open(path, encoding="utf-8") as fh:
        for n, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
                if not isinstance(rec, dict):
                    raise ValueError("a line must be a JSON object")
            except ValueError as exc:
                records.append({"id": f"<line {n}>", "_error": f"bad JSON on line {n}: {exc}"})
                continue
            rid = rec.get("id")
            if not isinstance(rid, str | int) or isinstance(rid, bool) or str(rid) == "":
                records.append({"id": f"<line {n}>", "_error": f"line {n}: 'id' missing"})
                continue
            rec["id"] = str(rid)
            if rec["id"] in seen:
                raise ValueError(
                    f"duplicate id {rec['id']!r} on lines {seen[rec['id']]} and {n} of {path}"
                )
            seen[rec["id"]] = n
            records.append(rec)
    return records


def done_ids(out: Path) -> set[str]:
    """Ids already in the output file; cuts off a trailing partial line (a killed write)."""
    if not out.exists():
        return set()
    with open(out, "rb+") as fh:
        data = fh.read()
        end = data.rfind(b"\n") + 1
        if end < len(data):
            fh.truncate(end)
            fh.flush()
            os.fsync(fh.fileno())
        data = data[:end]
    ids: set[str] = set()
    for line in data.splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue  # a garbled complete line: its sample is redone
        if isinstance(rec, dict) and "id" in rec:
            ids.add(str(rec["id"]))
    return ids


class ResultWriter:
    """Appends one whole JSON line per result, flushed and fsync'ed."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def write(self, result: dict[str, Any]) -> None:
        line = (json.dumps(result, separators=(",", ":")) + "\n").encode("utf-8")
        # One write of the whole line on an O_APPEND descriptor, then fsync: after a kill the file
        # ends with complete lines, or with one partial line that ``done_ids`` cuts off.
        view = memoryview(line)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        os.fsync(self._fd)

    def close(self) -> None:
        os.close(self._fd)

    def __enter__(self) -> ResultWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --- work done in each worker process --------------------------------------------------------

_WORKER: dict[str, Any] = {}


def _init_worker(search: dict[str, Any], mano_path: str | None) -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
    _WORKER.clear()
    _WORKER["search"] = SearchConfig.from_dict(search)
    _WORKER["mano_path"] = mano_path
    _WORKER["objects"] = {}


def _layer():
    if "layer" not in _WORKER:
        from forcegrasp.model.hand import HandLayer  # type: ignore[attr-defined]

        path = _WORKER.get("mano_path")
        _WORKER["layer"] = HandLayer.from_mano(path) if path else HandLayer.default()
    return _WORKER["layer"]


def _object(path: str, gravity: tuple[float, float, float], units: str):
    from forcegrasp.model.objects import load_object  # type: ignore[attr-defined]

    key = (path, gravity, units)
    cache: dict[Any, Any] = _WORKER["objects"]
    if key not in cache:
        if len(cache) >= 8:  # keep a few objects (and their convex decompositions) per worker
            cache.pop(next(iter(cache)))
        cache[key] = load_object(path, gravity=gravity, units=units)
    return cache[key]


def _unit_gravity(rec: dict[str, Any]) -> tuple[float, float, float]:
    g = rec.get("gravity", [0.0, 0.0, -1.0])
    if not (isinstance(g, list) and len(g) == 3):
        raise ValueError("'gravity' must be a list of 3 numbers")
    v = [float(x) for x in g]
    n = sum(x * x for x in v) ** 0.5
    if not n > 0 or n != n:
        raise ValueError("'gravity' must be a non-zero direction")
    return (v[0] / n, v[1] / n, v[2] / n)


def label_record(rec: dict[str, Any], base_dir: str) -> dict[str, Any]:
    """Label one input record (in a worker); never raises: failures come back with their reason."""
    import numpy as np

    from forcegrasp.model.labelling.label import label_grasp

    t0 = time.perf_counter()
    out: dict[str, Any] = {"id": rec.get("id"), "object": rec.get("object")}
    try:
        if "_error" in rec:
            raise ValueError(rec["_error"])
        obj_path = rec.get("object")
        if not isinstance(obj_path, str) or not obj_path:
            raise ValueError("'object' (a mesh path) is required")
        path = Path(obj_path)
        if not path.is_absolute():
            path = Path(base_dir) / path
        if not path.exists():
            raise FileNotFoundError(f"object mesh not found: {path}")
        hand = rec.get("hand")
        hand_mesh = rec.get("hand_mesh")
        if not isinstance(hand, dict) and not isinstance(hand_mesh, dict):
            raise ValueError("'hand' (MANO-format parameters) or 'hand_mesh' is required")
        frame = rec.get("hand_frame", "caller")
        if frame not in HAND_FRAMES:
            raise ValueError(f"'hand_frame' must be one of {HAND_FRAMES}, got {frame!r}")
        units = rec.get("units", "auto")
        obj = _object(str(path), _unit_gravity(rec), str(units))
        to_canonical = np.linalg.inv(obj.to_input)
        layer = None
        subject: Any
        if isinstance(hand, dict):
            layer = _layer()
            model = hand.get("model")
            if model is not None and model != getattr(layer, "name", model):
                raise ValueError(
                    f"hand model {model!r} does not match the hand layer {layer.name!r}"
                )
            subject = {k: hand.get(k) for k in ("global_orient", "hand_pose", "betas", "transl")}
            if frame == "caller":
                subject = _to_canonical(layer, subject, to_canonical)
        else:
            subject = _hand_mesh(dict(hand_mesh or {}), to_canonical if frame == "caller" else None)
        label = label_grasp(
            subject,
            obj,
            gravity_mps2=(0.0, 0.0, -STANDARD_GRAVITY),
            search=_WORKER.get("search") or SearchConfig(),
            layer=layer,
        )
        out.update(ok=True, label=label.to_dict())
    except Exception as exc:  # recorded, and the batch goes on
        out.update(ok=False, error=f"{type(exc).__name__}: {exc}")
    out["seconds"] = round(time.perf_counter() - t0, 4)
    return out


def _hand_mesh(d: dict[str, Any], t: Any):
    """A ``HandMesh`` from ``{"vertices": (V, 3) m, "parts": (V,)}``, moved by the rigid ``t``."""
    import numpy as np

    from forcegrasp.model.hand.types import HandMesh

    v = np.asarray(d.get("vertices"), dtype=np.float64)
    parts = np.asarray(d.get("parts"), dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or parts.shape != (len(v),):
        raise ValueError("'hand_mesh' needs vertices (V, 3) and parts (V,)")
    if t is not None:
        v = v @ np.asarray(t)[:3, :3].T + np.asarray(t)[:3, 3]
    faces = np.asarray(d.get("faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    return HandMesh(v, faces, faces, parts, np.zeros((21, 3)))


def _to_canonical(layer: Any, params: dict[str, Any], t: Any) -> dict[str, Any]:
    """MANO parameters in the caller frame -> the same hand in the canonical frame (rigid ``t``)."""
    import numpy as np
    import torch

    def tens(name: str, n: int) -> torch.Tensor:
        v = params.get(name)
        a = np.zeros(n) if v is None else np.asarray(v, dtype=np.float64).reshape(-1)
        if a.shape != (n,) or not np.all(np.isfinite(a)):
            raise ValueError(f"hand parameter {name!r} must be {n} finite numbers")
        return torch.as_tensor(a, dtype=torch.float32)[None]

    go, tr = layer.transform_params(
        tens("global_orient", 3),
        tens("transl", 3),
        tens("betas", 10),
        torch.as_tensor(np.asarray(t, dtype=np.float64), dtype=torch.float32),
    )[:2]
    return {
        "global_orient": np.asarray(go, dtype=np.float64).reshape(3),
        "hand_pose": params.get("hand_pose"),
        "betas": params.get("betas"),
        "transl": np.asarray(tr, dtype=np.float64).reshape(3),
    }


def _label_packed(args: tuple[dict[str, Any], str]) -> dict[str, Any]:
    return label_record(*args)


# --- the driver ------------------------------------------------------------------------------


def run_batch(
    input_path: Path,
    out_path: Path,
    workers: int = 1,
    search: SearchConfig | None = None,
    mano_path: str | None = None,
    progress: bool = True,
    limit: int | None = None,
) -> BatchSummary:
    """Label every record of ``input_path`` not yet in ``out_path``.

    Args:
        input_path: the dataset (JSON Lines, see the module doc).
        out_path: the results (JSON Lines, appended; created if missing).
        workers: processes; 1 labels in this process.
        search: search settings (the authors' protocol by default).
        mano_path: a MANO model file to pose the hands with (default: the shipped open hand).
        progress: show a tqdm bar on stderr.
        limit: label at most this many pending records (then stop; resumable).
    """
    t0 = time.perf_counter()
    cfg = search or SearchConfig()
    records = read_records(input_path)
    done = done_ids(out_path)
    pending = [r for r in records if r["id"] not in done]
    if limit is not None:
        pending = pending[: max(0, limit)]
    base = str(input_path.resolve().parent)
    labelled = failed = 0
    bar = _progress(len(pending), progress)
    with ResultWriter(out_path) as writer:
        for res in _results(pending, base, workers, cfg, mano_path):
            writer.write(res)
            if res.get("ok"):
                labelled += 1
            else:
                failed += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix(ok=labelled, failed=failed)
    if bar is not None:
        bar.close()
    return BatchSummary(
        total=len(records),
        skipped=len(done & _ids(records)),
        labelled=labelled,
        failed=failed,
        seconds=time.perf_counter() - t0,
    )


def _ids(records: Iterable[dict[str, Any]]) -> set[str]:
    return {r["id"] for r in records}


def _progress(total: int, on: bool):
    if not on:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc="labelling", unit="grasp", file=sys.stderr, dynamic_ncols=True)


def _results(
    pending: list[dict[str, Any]],
    base: str,
    workers: int,
    cfg: SearchConfig,
    mano_path: str | None,
) -> Iterator[dict[str, Any]]:
    if not pending:
        return
    if workers <= 1:
        _init_worker(cfg.to_dict(), mano_path)
        for rec in pending:
            yield label_record(rec, base)
        return
    import multiprocessing as mp

    # forkserver: workers fork from a clean, single-threaded server that imported the labelling
    # code once (no inherited torch/MuJoCo threads, no per-worker import time); spawn elsewhere.
    ctx: Any
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(
            ["forcegrasp.model.labelling.label", "forcegrasp.model.objects", "mujoco.rollout"]
        )
    else:  # pragma: no cover - not on Linux
        ctx = mp.get_context("spawn")
    with ctx.Pool(
        processes=workers, initializer=_init_worker, initargs=(cfg.to_dict(), mano_path)
    ) as pool:
        yield from pool.imap_unordered(_label_packed, [(r, base) for r in pending], chunksize=1)
