"""Training-data units on the service queue: a real ``forcegrasp worker`` process (SQLite storage,
and a real Redis) builds them, the driver stages and packs them; the records match a local build,
and a restarted driver re-queues nothing that is done."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_data_v2 import fast_units
from test_service_harness import Worker, _env

from forcegrasp.model.data.engine import run_units
from forcegrasp.model.data.folder import DatasetFolder
from forcegrasp.service.dataset_queue import INDEX, queue_results
from forcegrasp.service.jobs import SUCCEEDED
from forcegrasp.service.queue import Queue
from forcegrasp.service.settings import Settings


@pytest.mark.slow
def test_dataset_units_run_on_the_service_queue(tmp_path: Path, backend: dict[str, str]) -> None:
    env = _env(
        {
            "FORCEGRASP_DATA_DIR": str(tmp_path / "queue"),
            "FORCEGRASP_METHODS": "heuristic-wrap",
            "FORCEGRASP_JOB_LEASE_S": "5",
            "FORCEGRASP_QUEUE_NAME": f"data-{tmp_path.name}",
            **backend,
        }
    )
    settings = Settings.from_env(env)
    units = fast_units(["shape:1", "014_lemon"], 1)
    folder = DatasetFolder(tmp_path / "data")

    def from_queue(specs):  # type: ignore[no-untyped-def]
        return queue_results(specs, folder.path, settings, poll_s=0.2, timeout_s=300)

    worker = Worker(env, tmp_path / "worker.log")
    try:
        rep = run_units(units, folder, log=None, results=from_queue)
    finally:
        worker.stop()
    assert (rep.built, rep.failed, rep.records) == (2, 0, 4), rep.errors
    assert rep.cpu_s > 0
    # the jobs are ordinary job records of the service's store
    q = Queue(settings)
    try:
        jobs = q.store.list_jobs(limit=10)
        assert len(jobs) == 2 and {j.kind for j in jobs} == {"dataset-unit"}
        assert all(j.status == SUCCEEDED for j in jobs)
    finally:
        q.close()
    assert len((folder.path / INDEX).read_text().splitlines()) == 2
    # the same records as a build on this machine
    local = DatasetFolder(tmp_path / "local")
    run_units(units, local, log=None)
    assert sorted((r.key, r.maps_hash) for r in folder.records()) == sorted(
        (r.key, r.maps_hash) for r in local.records()
    )
    # a second run finds everything done: nothing queued
    again = run_units(units, folder, log=None, results=from_queue)
    assert (again.skipped, again.built) == (2, 0)
