"""Convex decomposition of an object, cached by mesh content in memory and on disk.

Methods:

- ``"vhacd"`` (default): V-HACD as shipped in pybullet (``pybullet.vhacd``), about 1 s on a
  16k-face YCB mesh with the parameters below. The architecture keeps simulators in
  ``model.labelling`` and ``model.evaluate``; this module is the one exception: pybullet is used here
  purely as a geometry tool (no physics client is created), because it is the fastest convex
  decomposition already in the dependencies (the ``vhacdx`` bindings took 2-4 s for 16-24 hulls on
  the same mesh and would be a new dependency). Its parameter sheet, printed on stdout at every call,
  is silenced at the file-descriptor level.
- ``"coacd"``: CoACD (``pip install coacd``), the authors' choice for labelling (threshold 0.05);
  far slower (76-118 s on the YCB mug), so only on request.

Parts are computed in the body frame (metres, CoM at origin, no gravity rotation) and cached under
``sha256(content_hash, scale, method, parameters)``; every gravity direction of one mesh reuses them.
Disk cache: ``$FORCEGRASP_DATA_DIR/convex`` or ``~/.cache/forcegrasp/convex`` (one ``.npz`` per key).
In-memory cache: the ``MEMORY_CACHE_ENTRIES`` most recently used decompositions (least recently used
dropped first), so a server that sees many different meshes stays within a bounded size.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import tempfile
import threading
from collections import OrderedDict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from forcegrasp.model.objects.types import GraspObject

log = logging.getLogger(__name__)

VHACD_PARAMS: dict[str, Any] = {
    "resolution": 100_000,
    "depth": 8,
    "concavity": 0.0025,
    "maxNumVerticesPerCH": 64,
    "minVolumePerCH": 0.0001,
}
COACD_PARAMS: dict[str, Any] = {"threshold": 0.05}
DECOMPOSE_VERSION = "1"

MEMORY_CACHE_ENTRIES = 32
_MEMORY: OrderedDict[str, list[tuple[np.ndarray, np.ndarray]]] = OrderedDict()
_MEMORY_LOCK = threading.Lock()
_FD_LOCK = threading.Lock()


def cache_dir() -> Path:
    """Folder of the on-disk caches: ``$FORCEGRASP_DATA_DIR`` or ``~/.cache/forcegrasp``."""
    root = os.environ.get("FORCEGRASP_DATA_DIR")
    return Path(root) if root else Path.home() / ".cache" / "forcegrasp"


def convex_parts(obj: GraspObject, method: str = "vhacd", **params: Any) -> list[trimesh.Trimesh]:
    """Convex parts of ``obj.mesh`` in the canonical frame (metres), cached.

    ``method``: ``"vhacd"`` (default) or ``"coacd"``; ``params`` override ``VHACD_PARAMS`` /
    ``COACD_PARAMS``. Each part is a watertight convex hull. If the decomposition returns nothing,
    the convex hull of the whole mesh is used (and a warning logged).
    """
    if method not in ("vhacd", "coacd"):
        raise ValueError(f"method must be 'vhacd' or 'coacd', not {method!r}")
    defaults = VHACD_PARAMS if method == "vhacd" else COACD_PARAMS
    unknown = set(params) - set(defaults)
    if unknown:
        raise ValueError(
            f"unknown {method} parameters {sorted(unknown)}; known: {sorted(defaults)}"
        )
    full = {**defaults, **params}
    key = decomposition_key(obj, method, full)
    memo = obj._cache.get("convex_" + key)
    if memo is not None:
        return memo
    parts = _memory_get(key)
    if parts is None:
        parts = _load_disk(key)
    if parts is None:
        body = obj.body_mesh()
        v, f = np.asarray(body.vertices), np.asarray(body.faces)
        raw = _vhacd(v, f, full) if method == "vhacd" else _coacd(v, f, full)
        hulls = [_hull(pv) for pv, _ in raw]
        parts = [h for h in hulls if h is not None]
        if not parts:
            log.warning("%s returned no parts for %s; using the convex hull", method, obj.name)
            hull = _hull(v)
            parts = [hull] if hull is not None else []
        _save_disk(key, parts)
    _memory_put(key, parts)
    rot = obj.body_rotation  # canonical = body @ rot (row vectors)
    out = [trimesh.Trimesh(pv @ rot, pf, process=False) for pv, pf in parts]
    obj._cache["convex_" + key] = out
    return out


def _memory_get(key: str) -> list[tuple[np.ndarray, np.ndarray]] | None:
    with _MEMORY_LOCK:
        parts = _MEMORY.get(key)
        if parts is not None:
            _MEMORY.move_to_end(key)
        return parts


def _memory_put(key: str, parts: list[tuple[np.ndarray, np.ndarray]]) -> None:
    with _MEMORY_LOCK:
        _MEMORY[key] = parts
        _MEMORY.move_to_end(key)
        while len(_MEMORY) > MEMORY_CACHE_ENTRIES:
            _MEMORY.popitem(last=False)


def decomposition_key(obj: GraspObject, method: str, params: dict[str, Any]) -> str:
    """Cache key: mesh content, scale, method, parameters and this module's version."""
    blob = json.dumps(
        [obj.content_hash, float(obj.scale_to_metres), method, params, DECOMPOSE_VERSION],
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def _hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    try:
        h = trimesh.convex.convex_hull(np.asarray(points, dtype=np.float64))
    except Exception:  # qhull fails on flat or tiny point sets: drop such a part
        return None
    if len(h.faces) < 4 or h.volume <= 0:
        return None
    return np.asarray(h.vertices, dtype=np.float64), np.asarray(h.faces, dtype=np.int64)


def _disk_path(key: str) -> Path:
    return cache_dir() / "convex" / f"{key}.npz"


def _load_disk(key: str) -> list[tuple[np.ndarray, np.ndarray]] | None:
    path = _disk_path(key)
    if not path.is_file():
        return None
    try:
        with np.load(path) as z:
            n = int(z["n"])
            return [(z[f"v{i}"], z[f"f{i}"]) for i in range(n)]
    except Exception as e:  # a damaged cache file is rebuilt, never trusted
        log.warning("ignoring unreadable decomposition cache %s: %s", path, e)
        return None


def _save_disk(key: str, parts: list[tuple[np.ndarray, np.ndarray]]) -> None:
    path = _disk_path(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {"n": np.array(len(parts))}
        for i, (v, f) in enumerate(parts):
            arrays[f"v{i}"], arrays[f"f{i}"] = v, f
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]
        os.replace(tmp, path)
    except OSError as e:  # a read-only cache folder only costs speed
        log.warning("could not write decomposition cache %s: %s", path, e)


@contextlib.contextmanager
def silence_fds() -> Iterator[None]:
    """Send fds 1 and 2 to /dev/null while the block runs (C-level prints included).

    Process-wide, so guarded by a lock; Python's own buffered output is flushed first.
    """
    import sys

    with _FD_LOCK:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        saved = [os.dup(1), os.dup(2)]
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            yield
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in (*saved, devnull):
                os.close(fd)


def _vhacd(
    vertices: np.ndarray, faces: np.ndarray, params: dict[str, Any]
) -> list[tuple[np.ndarray, np.ndarray]]:
    with silence_fds():  # pybullet prints its build time on import
        # Geometry use only: no physics client is connected (see the module docstring).
        import pybullet

    with tempfile.TemporaryDirectory(prefix="forcegrasp_vhacd_") as tmp:
        src, dst, logf = (os.path.join(tmp, n) for n in ("in.obj", "out.obj", "log.txt"))
        _write_obj(src, vertices, faces)
        with silence_fds():
            pybullet.vhacd(src, dst, logf, **params)
        if not os.path.isfile(dst):
            return []
        return read_obj_groups(Path(dst).read_text())


def _coacd(
    vertices: np.ndarray, faces: np.ndarray, params: dict[str, Any]
) -> list[tuple[np.ndarray, np.ndarray]]:
    try:
        import coacd
    except ImportError as e:
        raise ImportError(
            "method='coacd' needs the coacd package: pip install coacd (or forcegrasp[coacd])"
        ) from e
    with contextlib.suppress(Exception):
        coacd.set_log_level("error")
    mesh = coacd.Mesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64))
    with silence_fds():
        result = coacd.run_coacd(mesh, **params)
    return [(np.asarray(v), np.asarray(f)) for v, f in result]


def _write_obj(path: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    with open(path, "w") as fh:
        np.savetxt(fh, vertices, fmt="v %.9g %.9g %.9g")
        np.savetxt(fh, np.asarray(faces) + 1, fmt="f %d %d %d")


def read_obj_groups(text: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """Split an OBJ with ``o``/``g`` groups (V-HACD's output) into ``(vertices, faces)`` parts.

    Face indices in the file are global and 1-based; each part's are local and 0-based.
    """
    verts: list[list[float]] = []
    groups: list[list[list[int]]] = [[]]
    for line in text.splitlines():
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "v" and len(tok) >= 4:
            verts.append([float(tok[1]), float(tok[2]), float(tok[3])])
        elif tok[0] in ("o", "g"):
            if groups[-1]:
                groups.append([])
        elif tok[0] == "f" and len(tok) >= 4:
            idx = [int(t.split("/")[0]) for t in tok[1:]]
            idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
            for k in range(1, len(idx) - 1):
                groups[-1].append([idx[0], idx[k], idx[k + 1]])
    v_all = np.asarray(verts, dtype=np.float64).reshape(-1, 3)
    out = []
    for g in groups:
        if not g:
            continue
        f = np.asarray(g, dtype=np.int64)
        used, inv = np.unique(f, return_inverse=True)
        out.append((v_all[used], inv.reshape(-1, 3)))
    return out
