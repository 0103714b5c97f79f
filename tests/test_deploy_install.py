"""The container image's steps, run outside Docker (the engine does not run on these machines):
``deploy/install.sh`` (the Dockerfile's install step) into a new virtualenv, then the image's
ENTRYPOINT + CMD and HEALTHCHECK as the Dockerfile states them, from outside the source tree.

To keep CI short the new virtualenv sees the project's already-installed dependencies through a
``.pth`` file (like a base image layer holding them), so pip builds and installs only forcegrasp
itself, as a regular wheel. ``FORCEGRASP_TEST_DEPLOY_FULL=1`` runs the whole install instead
(torch and every dependency into a bare virtualenv; minutes).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import httpx
import pytest
import yaml
from test_service_harness import REPO, free_port

DEPLOY = REPO / "deploy"
FULL = os.environ.get("FORCEGRASP_TEST_DEPLOY_FULL") == "1"


def dockerfile_instruction(name: str) -> list[str]:
    """The JSON-array form of the Dockerfile's ``name`` instruction (ENTRYPOINT, CMD...)."""
    text = (DEPLOY / "Dockerfile").read_text()
    m = re.search(rf"^{name}\s+(\[.*\])\s*$", text, flags=re.M)
    assert m, f"no JSON-form {name} in the Dockerfile"
    return list(json.loads(m.group(1)))


def healthcheck_command() -> list[str]:
    text = (DEPLOY / "Dockerfile").read_text().replace("\\\n", " ")
    m = re.search(r"^HEALTHCHECK .*?CMD\s+(\[.*\])\s*$", text, flags=re.M)
    assert m, "no JSON-form HEALTHCHECK CMD"
    return list(json.loads(m.group(1)))


def copy_like_the_dockerfile(dest: Path) -> Path:
    """The source tree as the Dockerfile's ``COPY`` lines lay it out in ``/src``."""
    dest.mkdir(parents=True)
    for line in (DEPLOY / "Dockerfile").read_text().splitlines():
        parts = line.split()
        if not parts or parts[0] != "COPY":
            continue
        *sources, target = parts[1:]
        for src in sources:
            s = REPO / src
            t = dest / target / s.name if target.endswith("/") else dest / target
            t.parent.mkdir(parents=True, exist_ok=True)
            if s.is_dir():
                shutil.copytree(s, t, symlinks=True, ignore=shutil.ignore_patterns("__pycache__"))
            else:
                shutil.copy2(s, t)
    return dest


def test_dockerfile_and_compose_agree_with_the_service() -> None:
    text = (DEPLOY / "Dockerfile").read_text()
    assert re.search(r"^USER\s+forcegrasp\s*$", text, flags=re.M), "the image must not run as root"
    assert "deploy/install.sh" in text and "HEALTHCHECK" in text
    assert dockerfile_instruction("ENTRYPOINT") == ["forcegrasp"]
    assert dockerfile_instruction("CMD")[0] == "serve"
    compose = yaml.safe_load((DEPLOY / "compose.yaml").read_text())
    svc = compose["services"]
    assert set(svc) == {"api", "worker", "redis"}
    assert svc["api"]["image"] == svc["worker"]["image"]
    assert svc["worker"]["command"][0] == "worker" and svc["api"]["command"][0] == "serve"
    for name in ("api", "worker"):
        env = svc[name]["environment"]
        assert env["FORCEGRASP_REDIS_URL"].startswith("redis://redis:")
    # every variable compose sets is one the settings object knows
    from forcegrasp.service.settings import PREFIX, Settings

    known = {PREFIX + f.upper() for f in Settings.__dataclass_fields__ if f != "extra"}
    for name in ("api", "worker"):
        assert set(svc[name]["environment"]) <= known, set(svc[name]["environment"]) - known


@pytest.mark.slow
def test_install_script_and_entry_commands_in_a_clean_virtualenv(tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    base_python = getattr(sys, "_base_executable", sys.executable)
    subprocess.run([base_python, "-m", "venv", str(venv)], check=True)
    if not FULL:
        site = Path(
            subprocess.check_output(
                [
                    str(venv / "bin/python"),
                    "-c",
                    "import sysconfig; print(sysconfig.get_paths()['purelib'])",
                ],
                text=True,
            ).strip()
        )
        (site / "_forcegrasp_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    # PYTHONPATH out too: the installed copy, not this checkout, must be the one imported
    env = {
        k: v for k, v in os.environ.items() if not k.startswith("FORCEGRASP_") and k != "PYTHONPATH"
    }
    env["PYTHON"] = base_python
    t0 = time.time()
    src = copy_like_the_dockerfile(tmp_path / "src")
    r = subprocess.run(
        ["sh", str(src / "deploy/install.sh"), str(venv), str(src)],
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    install_s = time.time() - t0
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    check = json.loads(r.stdout[r.stdout.index("{") :])
    assert check["queue"] is True and set(check["methods"].values()) == {"loaded"}, check
    print(f"install.sh took {install_s:.1f} s ({'full' if FULL else 'deps pre-installed'})")

    # the installed copy is the one that runs: a wheel in the venv, package data included
    where = subprocess.check_output(
        [
            str(venv / "bin/python"),
            "-c",
            "import forcegrasp, forcegrasp.model.hand as h, pathlib; "
            "print(forcegrasp.__file__); print(sorted(p.name for p in pathlib.Path(h.__file__).parent.glob('data/*')))",
        ],
        cwd="/",
        env=env,
        text=True,
    ).splitlines()
    assert where[0].startswith(str(venv)), where
    assert ".npz" in where[1], where

    # ENTRYPOINT + CMD as the Dockerfile has them, on loopback and a free port
    cmd = dockerfile_instruction("ENTRYPOINT") + dockerfile_instruction("CMD")
    port = free_port()
    cmd = [{"0.0.0.0": "127.0.0.1", "8000": str(port)}.get(a, a) for a in cmd]
    cmd[0] = str(venv / "bin" / cmd[0])
    data = tmp_path / "data"
    run_env = {
        **env,
        "FORCEGRASP_DATA_DIR": str(data),
        "FORCEGRASP_METHODS": "palm-under",
        "FORCEGRASP_TORCH_THREADS": "1",
        "PATH": f"{venv / 'bin'}:{env.get('PATH', '')}",
    }
    log = open(tmp_path / "serve.log", "wb")
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=run_env, stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.time() + 120
        while True:
            assert proc.poll() is None, (tmp_path / "serve.log").read_text()[-3000:]
            try:
                if httpx.get(url + "/v1/ready", timeout=3).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert time.time() < deadline, (tmp_path / "serve.log").read_text()[-3000:]
            time.sleep(0.3)
        # the HEALTHCHECK command, with the image's python (the venv's here)
        hc = [a.replace("8000", str(port)) for a in healthcheck_command()]
        hc[0] = str(venv / "bin/python")
        assert subprocess.run(hc, timeout=30).returncode == 0, shlex.join(hc)
        import trimesh

        stl = bytes(trimesh.creation.box((0.06, 0.05, 0.08)).export(file_type="stl"))
        r2 = httpx.post(
            url + "/v1/grasps",
            files={"mesh": ("box.stl", stl)},
            data={"params": json.dumps({"n": 1, "method": "palm-under"})},
            timeout=120,
        )
        assert r2.status_code == 200, r2.text
        assert len(r2.json()["grasps"]) == 1
        assert (data / "queue.db").exists() and (data / "jobs.db").exists()
        # `docker stop`: SIGTERM, then a clean exit (uvicorn re-raises the signal after shutting down)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0, (tmp_path / "serve.log").read_text()[-3000:]
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()
