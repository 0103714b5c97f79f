"""Keeping a long-running process's memory flat: the garbage-collector policy of the API and workers.

Why (measured, issue 13): every ``trimesh.Trimesh`` is in a reference cycle (its ``visual``, ``ray``,
``nearest`` and ``permutate`` helpers point back at it), so the meshes a request builds (seven of
16k faces for one ``POST /v1/grasps`` with heuristic-wrap: the loader's, the repair's, the canonical
one, ...) are freed only by the cyclic collector, together with their numpy arrays and the native
r-tree of their ray intersector (libspatialindex, about 1 MB for 16k triangles, which the collector
does not see). Python runs a full (generation-2) collection only when the objects that survived
into it reach a quarter of the long-lived ones, and after importing torch, scipy and trimesh a
process holds about 227k of those: in 100 sequential requests no full collection ran, and RSS grew
by about 3 MB per request.

The policy: once the models are loaded, :func:`freeze_startup_heap` moves everything alive to the
permanent generation (``gc.freeze``), so the collector no longer walks the import-time heap and a
full collection costs about 1 ms instead of 180 ms; :func:`collect_request_garbage` then runs one
after each request or job, so a request's meshes are freed before the next one starts.
"""

from __future__ import annotations

import gc
import logging

log = logging.getLogger("forcegrasp.service")


def freeze_startup_heap() -> int:
    """Collect once, then freeze every live object (imports, loaded models). Returns how many."""
    gc.collect()
    gc.freeze()
    n = gc.get_freeze_count()
    log.debug("froze %d startup objects out of the collector's reach", n)
    return n


def collect_request_garbage() -> int:
    """A full collection of what is not frozen (about 1 ms after ``freeze_startup_heap``)."""
    return gc.collect()


def rss_mb() -> float:
    """Resident memory of this process in MiB (Linux ``/proc``; NaN elsewhere)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")
