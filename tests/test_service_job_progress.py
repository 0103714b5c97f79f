"""A queued generation reports progress as it goes and stops promptly when cancelled, for the
physics synthesizer and for the generator's ranked method (draws, keypoints, optimiser steps and
the ranking all report).

Real server, real worker process: the job's record is read over HTTP while it runs. Before this,
progress jumped from 0 to 1 and the cancel was seen only in that last callback, so a cancelled
job ran to its end (the generator methods until 2026-12-25). How promptly the worker stops is shown by a second job, which the
single worker can start only once it has given up the first; the bound is generous (the shared test
machine is slow), far below what the first job would take to finish.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import httpx
import pytest
from test_service_harness import Server, box_stl, mesh_files

pytestmark = pytest.mark.slow

STOP_BOUND_S = 30.0


def _poll(c: httpx.Client, job_id: str) -> dict:
    r = c.get(f"/v1/jobs/{job_id}")
    assert r.status_code == 200, r.text[:300]
    return r.json()  # type: ignore[no-any-return]


@pytest.mark.parametrize("method", ["physics", "force-aware-ranked"])
def test_a_job_reports_progress_and_stops_promptly_on_cancel(tmp_path: Path, method: str) -> None:
    env = {"FORCEGRASP_SYNC_MAX_N": "0", "FORCEGRASP_METHODS": f"{method},heuristic-wrap"}
    srv = Server(tmp_path, workers=1, env=env)
    try:
        assert srv.wait_ready()["ready"] is True
        mesh = box_stl()
        with httpx.Client(base_url=srv.url, timeout=60) as c:
            params = json.dumps({"n": 16, "method": method})
            r = c.post("/v1/grasps", **mesh_files(mesh, "box.stl", params))
            assert r.status_code == 202, r.text[:300]
            a = r.json()["job_id"]
            seen: list[float] = []
            t0 = time.monotonic()
            while time.monotonic() - t0 < 240:
                j = _poll(c, a)
                assert j["status"] in ("queued", "running"), j
                if j["status"] == "running" and 0.0 < j["progress"] < 1.0:
                    if not seen or j["progress"] > seen[-1]:
                        seen.append(j["progress"])
                if len(seen) >= 2:
                    break
                time.sleep(0.3)
            # At least two distinct intermediate values: progress per optimisation step, not 0 -> 1.
            assert len(seen) >= 2, seen

            r = c.delete(f"/v1/jobs/{a}")
            assert r.status_code == 200 and r.json()["status"] == "cancelled", r.text[:300]
            t_cancel = time.monotonic()
            params = json.dumps({"n": 1, "method": "heuristic-wrap"})
            r = c.post("/v1/grasps", **mesh_files(mesh, "box.stl", params))
            assert r.status_code == 202, r.text[:300]
            b = r.json()["job_id"]
            while time.monotonic() - t_cancel < 120:
                if _poll(c, b)["status"] in ("running", "succeeded"):
                    break
                time.sleep(0.2)
            waited = time.monotonic() - t_cancel
            assert waited < STOP_BOUND_S, (
                f"the worker took {waited:.1f} s to drop the cancelled job"
            )
            ja = _poll(c, a)
            assert ja["status"] == "cancelled" and ja.get("result") is None, ja

            # The finished job cannot be cancelled again; the message says why in plain words.
            r = c.delete(f"/v1/jobs/{a}")
            assert r.status_code == 409, r.text[:300]
            assert r.json()["message"].startswith("the job was already cancelled"), r.text
    finally:
        srv.stop()
