"""deploy/compose.yaml against the image it names, built by deploy/build-local.sh (.ci/run builds it
before the tests): each service's command, environment, Redis URL and volumes, run inside the
image as compose would run them, against a real redis-server on loopback.

What stands in for the compose engine (no Docker engine runs here): the api and the worker are
commands in one working container of the image (``buildah run --isolation chroot``, host network),
each with its own folder mounted on its named volume's path; the name ``redis`` resolves to
127.0.0.1 inside it (``--add-host``); the ports (8000, Redis' 6379) become free ports, as a port
mapping would do. The ``redis`` service is the host's redis-server with the compose command.
Skipped, with the reason, where the image has not been built (e.g. outside CI).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from test_service_harness import REPO

sys.path.insert(0, str(REPO / "deploy"))
import local_image  # noqa: E402  (deploy/local_image.py: standard library only)

IMAGE = os.environ.get("FORCEGRASP_IMAGE", "localhost/forcegrasp:cpu")
COMPOSE = REPO / "deploy" / "compose.yaml"


def _skip_reason() -> str | None:
    if os.geteuid() != 0 or shutil.which("buildah") is None:
        return "needs root and buildah (apt-get install -y buildah podman debootstrap)"
    if shutil.which("redis-server") is None:
        return "needs redis-server (apt-get install -y redis-server)"
    if not local_image.image_exists(IMAGE):
        return f"image {IMAGE} not built: run deploy/build-local.sh first (.ci/run does)"
    if local_image.image_source_hash(IMAGE) != local_image.source_hash(REPO):
        return f"image {IMAGE} was built from another source tree: run deploy/build-local.sh"
    return None


SKIP = _skip_reason()
pytestmark = [
    pytest.mark.slow,
    pytest.mark.redis,
    pytest.mark.skipif(SKIP is not None, reason=str(SKIP)),
]


def interpolate(value: str, env: dict[str, str]) -> str:
    """Compose's ``${VAR}``, ``${VAR:-default}`` and ``${VAR-default}``, from ``env``."""

    def sub(m: re.Match[str]) -> str:
        name, op, default = m.group(1), m.group(2), m.group(3) or ""
        if op == ":-":
            return env.get(name) or default
        if op == "-":
            return env.get(name, default)
        return env.get(name, "")

    return re.sub(r"\$\{(\w+)(?:(:?-)([^}]*))?\}", sub, value)


def _service_env(svc: dict[str, Any]) -> dict[str, str]:
    env = svc.get("environment") or {}
    assert isinstance(env, dict), "environment as a mapping"
    return {k: interpolate(str(v), {}) for k, v in env.items()}


def _wait_job(base_url: str, job_id: str, timeout_s: float) -> dict[str, Any]:
    t0 = time.time()
    while True:
        status, raw = local_image.http("GET", f"{base_url}/v1/jobs/{job_id}", timeout_s=10)
        assert status == 200, raw
        job = json.loads(raw)
        if job["status"] in ("succeeded", "failed", "cancelled"):
            return dict(job)
        assert time.time() - t0 < timeout_s, f"job still {job['status']} after {timeout_s} s"
        time.sleep(0.5)


@pytest.fixture
def image() -> Iterator[str]:
    """The image, with no build replacing it meanwhile (the build lock, shared)."""
    with local_image.image_lock():
        if (why := _skip_reason()) is not None:  # a build may have run while we waited
            pytest.skip(why)
        yield IMAGE


def test_compose_services_run_in_the_image_against_redis(tmp_path: Path, image: str) -> None:
    compose = yaml.safe_load(COMPOSE.read_text())
    svc = compose["services"]
    cfg = local_image.image_config(image)
    entry = list(cfg["Entrypoint"])

    # the image compose names is the one built here (podman spells Docker's short name localhost/)
    for name in ("api", "worker"):
        assert image in (svc[name]["image"], "localhost/" + svc[name]["image"]), svc[name]["image"]
    assert svc["api"]["build"]["dockerfile"] == "deploy/Dockerfile"
    assert (COMPOSE.parent / svc["api"]["build"]["context"] / "deploy/Dockerfile").is_file()

    # volumes: named volumes on the path the image declares as its VOLUME
    image_volumes = set(cfg.get("Volumes") or {})
    mounts: dict[str, dict[str, str]] = {}
    for name in ("api", "worker"):
        mounts[name] = {}
        for spec in svc[name]["volumes"]:
            volume, inside = spec.split(":")[:2]
            assert volume in compose["volumes"], f"{name}: {volume} is not a named volume"
            assert inside in image_volumes, f"{name} mounts {inside}; image VOLUME {image_volumes}"
            host = tmp_path / volume
            host.mkdir()
            # a new named volume starts as a copy of the image's folder: owned by the image's user
            os.chown(host, 10001, 10001)
            mounts[name][str(host)] = inside

    # the api's published port is the one its command listens on
    api_cmd = list(svc["api"]["command"])
    published = [p.split(":")[-1] for p in svc["api"]["ports"]]
    assert api_cmd[api_cmd.index("--port") + 1] in published, (api_cmd, published)

    # redis: the compose command on a free port, the compose healthcheck (redis-cli ping)
    redis_port = local_image.free_port()
    r_cmd = list(svc["redis"]["command"])
    assert r_cmd[0] == "redis-server"
    redis_dir = tmp_path / "redis-data"
    redis_dir.mkdir()
    redis_log = open(tmp_path / "redis.log", "wb")
    redis = subprocess.Popen(
        [*r_cmd, "--port", str(redis_port), "--bind", "127.0.0.1", "--dir", str(redis_dir)],
        stdout=redis_log,
        stderr=subprocess.STDOUT,
    )
    api_port = local_image.free_port()
    base_url = f"http://127.0.0.1:{api_port}"
    try:
        hc = svc["redis"]["healthcheck"]["test"]
        assert hc[0] == "CMD"
        for _ in range(100):
            ping = subprocess.run(  # redis-cli's options go before its command
                [hc[1], "-p", str(redis_port), *hc[2:]], capture_output=True, text=True
            )
            if ping.stdout.strip() == "PONG":
                break
            time.sleep(0.1)
        assert ping.stdout.strip() == "PONG", ping

        envs = {}
        for name in ("api", "worker"):
            env = _service_env(svc[name])
            url = env["FORCEGRASP_REDIS_URL"]
            assert url.startswith("redis://redis:6379/"), url
            env["FORCEGRASP_REDIS_URL"] = url.replace("redis:6379", f"redis:{redis_port}")
            envs[name] = env
        assert envs["api"]["FORCEGRASP_WORKERS"] == "0"

        with local_image.Container(image, add_hosts={"redis": "127.0.0.1"}) as c:
            logs = {n: tmp_path / f"{n}.log" for n in ("api", "worker")}
            with open(logs["api"], "wb") as api_log, open(logs["worker"], "wb") as worker_log:
                worker = c.start(
                    entry + list(svc["worker"]["command"]),
                    worker_log,
                    env=envs["worker"],
                    volumes=mounts["worker"],
                )
                api = c.start(
                    entry + local_image.with_port(api_cmd, "127.0.0.1", api_port),
                    api_log,
                    env=envs["api"],
                    volumes=mounts["api"],
                )
                local_image.wait_ready(base_url, api, logs["api"], timeout_s=600)
                status, raw = local_image.http("GET", base_url + "/v1/ready")
                ready = json.loads(raw)
                assert ready["queue"] == "redis", ready

                # more grasps than FORCEGRASP_SYNC_MAX_N (8): queued, so only the worker can run it
                status, accepted = local_image.post_mesh(
                    base_url, {"n": 9, "method": "palm-under", "seed": 1}
                )
                assert status == 202, (status, accepted)
                job = _wait_job(base_url, accepted["job_id"], timeout_s=600)
                assert job["status"] == "succeeded", (job, logs["worker"].read_text()[-3000:])
                assert len(job["result"]["grasps"]) == 9
                assert worker.poll() is None, logs["worker"].read_text()[-3000:]

                # state went to Redis, not to the volumes' SQLite files
                keys = subprocess.run(
                    ["redis-cli", "-p", str(redis_port), "--scan"], capture_output=True, text=True
                ).stdout.split()
                assert keys, "nothing in Redis"
                for host in [*mounts["api"], *mounts["worker"]]:
                    assert not list(Path(host).glob("*.db")), sorted(os.listdir(host))

                # the image's HEALTHCHECK in the api's container
                check = [
                    a.replace("127.0.0.1:8000", f"127.0.0.1:{api_port}")
                    for a in cfg["Healthcheck"]["Test"][1:]
                ]
                assert c.run(check).returncode == 0

                assert c.stop(worker) == 0, logs["worker"].read_text()[-3000:]
                assert c.stop(api) == 0, logs["api"].read_text()[-3000:]
                assert not c.pids()
    finally:
        redis.terminate()
        redis.wait(10)
        redis_log.close()
