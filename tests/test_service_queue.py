"""The queue and its job records on real servers and workers, with SQLite and with a real Redis:
generation and labelling end to end, a worker killed with SIGKILL in the middle of a labelling job
(retried, or failed with a reason: never lost, never left running), and an API restarted with jobs
queued (they all complete)."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from test_service_harness import RedisServer, Server, Worker, _env, cylinder_obj, mesh_files

FAST = {
    "FORCEGRASP_JOB_LEASE_S": "2",
    "FORCEGRASP_REAPER_INTERVAL_S": "0.5",
    "FORCEGRASP_METHODS": "heuristic-wrap",
    "FORCEGRASP_SYNC_MAX_N": "2",
}


def wait_job(
    c: httpx.Client, job_id: str, timeout: float = 120.0, until: Any = None
) -> dict[str, Any]:
    t0 = time.time()
    while time.time() - t0 < timeout:
        j = c.get(f"/v1/jobs/{job_id}").json()
        if until(j) if until else j["status"] in ("succeeded", "failed", "cancelled"):
            return j  # type: ignore[no-any-return]
        time.sleep(0.2)
    raise AssertionError(f"job {job_id} still {j['status']} after {timeout} s: {j}")


def some_hands(c: httpx.Client, n: int) -> list[dict[str, Any]]:
    """Hands from the real service (the heuristic-wrap reference method, synchronous)."""
    hands: list[dict[str, Any]] = []
    while len(hands) < n:
        r = c.post(
            "/v1/grasps",
            **mesh_files(
                cylinder_obj(),
                "cyl.obj",
                json.dumps({"n": 2, "method": "heuristic-wrap", "seed": len(hands)}),
            ),
        )
        assert r.status_code == 200, r.text
        hands += [g["hand"] for g in r.json()["grasps"]]
    return hands[:n]


def submit_labels(c: httpx.Client, hands: list[dict[str, Any]]) -> str:
    r = c.post("/v1/labels", **mesh_files(cylinder_obj(), "cyl.obj", json.dumps({"hands": hands})))
    assert r.status_code == 202, r.text
    return str(r.json()["job_id"])


def running(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


def worker_pid(job: dict[str, Any], server: Server, env: dict[str, str]) -> int:
    """The pid of the worker holding ``job`` (from the job record's worker id host:pid:tag)."""
    from forcegrasp.service.queue import make_store
    from forcegrasp.service.settings import Settings

    store = make_store(Settings.from_env(env))
    try:
        rec = store.get(job["id"])
        assert rec is not None and rec.worker_id, rec
        return int(rec.worker_id.split(":")[1])
    finally:
        store.close()


def test_generation_and_labels_end_to_end(tmp_path: Path, backend: dict[str, str]) -> None:
    env = {**FAST, **backend}
    s = Server(tmp_path, workers=1, env=env)
    try:
        with httpx.Client(base_url=s.url, timeout=120) as c:
            ready = s.wait_ready()
            assert ready.get("ready") is True, ready
            # n above FORCEGRASP_SYNC_MAX_N: the generation goes through the queue
            r = c.post(
                "/v1/grasps",
                **mesh_files(
                    cylinder_obj(), "cyl.obj", json.dumps({"n": 3, "method": "heuristic-wrap"})
                ),
            )
            assert r.status_code == 202, r.text
            gen = wait_job(c, r.json()["job_id"])
            assert gen["status"] == "succeeded", gen
            assert gen["kind"] == "grasps" and gen["progress"] == 1.0 and gen["attempts"] == 1
            assert len(gen["result"]["grasps"]) == 3 and gen["result"]["method"] == "heuristic-wrap"
            hands = [g["hand"] for g in gen["result"]["grasps"][:2]]
            job_id = submit_labels(c, hands)
            done = wait_job(c, job_id)
            assert done["status"] == "succeeded", done
            labels = done["result"]["labels"]
            assert len(labels) == 2
            # a wrap around a 1 kg cylinder: some contacts, forces that are forces
            assert any(lab["contacts"] for lab in labels)
            for lab in labels:
                for ct in lab["contacts"]:
                    assert ct["normal_force"] >= 0.0 and 0 <= ct["part"] < 16
            listed = {
                j["id"] for j in c.get("/v1/jobs", params={"status": "succeeded"}).json()["jobs"]
            }
            assert {job_id, gen["id"]} <= listed
    finally:
        s.stop()


def test_killed_worker_job_is_retried_then_failed_never_left_running(
    tmp_path: Path, backend: dict[str, str]
) -> None:
    """SIGKILL the worker mid-labelling: the reaper re-queues the job once its lease runs out and a
    fresh worker finishes it; killed on its last run too, it is failed with ``worker_lost``."""
    env = {**FAST, **backend, "FORCEGRASP_JOB_MAX_ATTEMPTS": "2"}
    s = Server(tmp_path, workers=0, env=env)
    wenv = _env({"FORCEGRASP_DATA_DIR": str(tmp_path), **env})
    workers: list[Worker] = []
    try:
        with httpx.Client(base_url=s.url, timeout=120) as c:
            s.wait_ready()
            hands = some_hands(c, 2)

            def run_until_running(job_id: str) -> dict[str, Any]:
                workers.append(Worker(wenv, tmp_path / f"worker{len(workers)}.log"))
                return wait_job(c, job_id, until=lambda j: j["status"] == "running")

            # job A: killed once, then completes on its second run
            a = submit_labels(c, hands)
            ja = run_until_running(a)
            pid = worker_pid(ja, s, wenv)
            assert pid == workers[-1].proc.pid
            os.kill(pid, signal.SIGKILL)
            workers[-1].proc.p.wait()
            back = wait_job(c, a, until=lambda j: j["status"] != "running", timeout=30)
            assert back["status"] == "queued" and back["attempts"] == 1, back
            run_until_running(a)
            done = wait_job(c, a)
            assert done["status"] == "succeeded" and done["attempts"] == 2, done
            assert len(done["result"]["labels"]) == 2

            # job B: killed on both of its runs -> failed with a reason
            b = submit_labels(c, hands)
            jb = wait_job(c, b, until=lambda j: j["status"] == "running")  # worker 2 took it
            os.kill(worker_pid(jb, s, wenv), signal.SIGKILL)
            back = wait_job(c, b, until=lambda j: j["status"] != "running", timeout=30)
            assert back["status"] == "queued" and back["attempts"] == 1, back
            jb = run_until_running(b)
            assert jb["attempts"] == 2
            os.kill(worker_pid(jb, s, wenv), signal.SIGKILL)
            fb = wait_job(c, b, timeout=30)
            assert fb["status"] == "failed" and fb["attempts"] == 2, fb
            assert fb["error"]["code"] == "worker_lost" and "run 2 of 2" in fb["error"]["message"]
    finally:
        for w in workers:
            w.proc.kill()
        s.stop()


def test_api_restart_with_queued_jobs_they_all_complete(
    tmp_path: Path, backend: dict[str, str]
) -> None:
    env = {**FAST, **backend}
    s = Server(tmp_path, workers=0, env=env)
    try:
        with httpx.Client(base_url=s.url, timeout=120) as c:
            s.wait_ready()
            hands = some_hands(c, 2)
            ids = [submit_labels(c, [h]) for h in [*hands, hands[0]]]
            assert all(c.get(f"/v1/jobs/{i}").json()["status"] == "queued" for i in ids)
    finally:
        s.stop()
    s2 = Server(tmp_path, workers=1, env=env)  # same data dir / Redis, now with a worker
    try:
        with httpx.Client(base_url=s2.url, timeout=120) as c:
            finals = [wait_job(c, i, timeout=180) for i in ids]
            assert [f["status"] for f in finals] == ["succeeded"] * 3, finals
            assert all(len(f["result"]["labels"]) == 1 for f in finals)
    finally:
        s2.stop()


def test_serve_restarts_a_killed_local_worker(tmp_path: Path) -> None:
    """``forcegrasp serve``'s own worker: killed mid-job, restarted by serve, the job completes."""
    s = Server(tmp_path, workers=1, env=FAST)
    wenv = _env({"FORCEGRASP_DATA_DIR": str(tmp_path), **FAST})
    try:
        with httpx.Client(base_url=s.url, timeout=120) as c:
            s.wait_ready()
            hands = some_hands(c, 2)
            job_id = submit_labels(c, hands)
            j = wait_job(c, job_id, until=lambda j: j["status"] == "running")
            os.kill(worker_pid(j, s, wenv), signal.SIGKILL)
            done = wait_job(c, job_id, timeout=180)
            assert done["status"] == "succeeded" and done["attempts"] == 2, done
            # serve itself killed: its worker goes with it (no orphans)
            second = worker_pid(done, s, wenv)
            s.proc.kill()
            t0 = time.time()
            while time.time() - t0 < 20 and running(second):
                time.sleep(0.2)
            assert not running(second), "the worker outlived forcegrasp serve"
    finally:
        s.stop()


@pytest.mark.redis
def test_redis_outage_is_a_503_not_a_crash(tmp_path: Path) -> None:
    r = RedisServer(tmp_path)
    s = Server(tmp_path, workers=0, env={**FAST, "FORCEGRASP_REDIS_URL": r.url})
    try:
        with httpx.Client(base_url=s.url, timeout=60) as c:
            s.wait_ready()
            assert c.get("/v1/jobs").status_code == 200
            r.stop()
            resp = c.get("/v1/jobs")
            assert resp.status_code == 503 and resp.json()["code"] == "queue_unavailable", resp.text
            ready = c.get("/v1/ready")
            assert (
                ready.status_code == 503 and ready.json()["details"][0]["checks"]["queue"] is False
            )
            assert c.get("/v1/health").status_code == 200
    finally:
        s.stop()
