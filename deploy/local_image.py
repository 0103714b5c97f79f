"""Run the built image without a Docker engine: containers made with ``buildah from`` and commands
run in them with ``buildah run --isolation chroot`` (host network, so a server in the container
answers on 127.0.0.1). Standard library only: deploy/build-local.sh runs it with the host's python3,
and tests/test_deploy_image.py imports it.

``python3 deploy/local_image.py smoke IMAGE`` is the smoke test build-local.sh ends with: the image's
ENTRYPOINT + CMD (``forcegrasp serve``) on a free port, ``/v1/ready``, a mesh POSTed to
``/v1/grasps``, the image's HEALTHCHECK command, then SIGTERM and a clean exit.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

STORAGE = ["--storage-driver", "vfs"]
#: containers this module makes are named with this prefix: build-local.sh removes leftovers
PREFIX = "forcegrasp-local-"


def buildah(*args: str, **kw: Any) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["buildah", *STORAGE, *args], check=True, text=True, **kw)


def image_exists(image: str) -> bool:
    r = subprocess.run(
        ["buildah", *STORAGE, "inspect", "--type", "image", image], capture_output=True, text=True
    )
    return r.returncode == 0


def image_config(image: str) -> dict[str, Any]:
    """The image's Docker config: Entrypoint, Cmd, Env, User, WorkingDir, Healthcheck..."""
    out = buildah("inspect", "--type", "image", image, capture_output=True).stdout
    return dict(json.loads(out)["Docker"]["config"])


#: build-local.sh holds this file locked (exclusive) while it builds; users of the image take it
#: shared (``image_lock``) so that no build replaces the image or removes their containers under them
LOCK_PATH = Path("/tmp/forcegrasp-build-local.lock")


@contextlib.contextmanager
def image_lock(timeout_s: float = 1800) -> Iterator[None]:
    """Hold the build lock shared: wait (up to ``timeout_s``) for a running build to finish."""
    with open(LOCK_PATH, "a") as f:
        t0 = time.time()
        while True:
            try:
                fcntl.flock(f, fcntl.LOCK_SH | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.time() - t0 > timeout_s:
                    raise TimeoutError(f"{LOCK_PATH}: a build held it {timeout_s:.0f} s") from None
                time.sleep(2)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


#: the image label build-local.sh sets: source_hash() of the tree the image was built from
SOURCE_LABEL = "org.forcegrasp.source-hash"


def source_hash(repo: Path) -> str:
    """sha256 over the Dockerfile and what its COPY lines take from ``repo`` (paths, file bytes,
    symlink targets; caches left out): tells whether an image was built from this tree."""
    dockerfile = repo / "deploy" / "Dockerfile"
    paths = ["deploy/Dockerfile"]
    for line in dockerfile.read_text().splitlines():
        parts = line.split()
        if parts[:1] == ["COPY"]:
            paths += [a for a in parts[1:-1] if not a.startswith("--")]
    h = hashlib.sha256()
    for rel in sorted(paths):
        top = repo / rel
        files = [top] if not top.is_dir() else sorted(top.rglob("*"))
        for f in files:
            name = f.relative_to(repo).as_posix()
            if "__pycache__" in f.parts or f.suffix == ".pyc" or ".egg-info" in name:
                continue
            if f.is_symlink():
                h.update(f"L {name} {os.readlink(f)}\n".encode())
            elif f.is_file():
                h.update(f"F {name} ".encode() + hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def image_source_hash(image: str) -> str:
    labels = image_config(image).get("Labels") or {}
    return str(labels.get(SOURCE_LABEL, ""))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Container:
    """A working container of ``image``; ``with Container(img) as c: c.start([...])``."""

    def __init__(self, image: str, add_hosts: dict[str, str] | None = None) -> None:
        self.image = image
        self.name = PREFIX + uuid.uuid4().hex[:8]
        self.add_hosts = add_hosts or {}
        self.procs: list[subprocess.Popen[bytes]] = []
        self.roots: set[str] = set()

    def __enter__(self) -> Container:
        hosts = [f"--add-host={h}:{ip}" for h, ip in self.add_hosts.items()]
        buildah(
            "from", "--pull=never", "--name", self.name, *hosts, self.image, capture_output=True
        )
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            if p.poll() is None:
                self.stop(p, timeout_s=5)
        subprocess.run(["buildah", *STORAGE, "rm", self.name], capture_output=True)

    def run_args(
        self,
        cmd: list[str],
        env: dict[str, str] | None = None,
        volumes: dict[str, str] | None = None,
    ) -> list[str]:
        args = ["buildah", *STORAGE, "run", "--isolation", "chroot"]
        for k, v in (env or {}).items():
            args += ["-e", f"{k}={v}"]
        for host, inside in (volumes or {}).items():
            args += ["-v", f"{host}:{inside}"]
        return [*args, self.name, "--", *cmd]

    def run(
        self, cmd: list[str], timeout_s: float = 60, **kw: Any
    ) -> subprocess.CompletedProcess[str]:
        """Run ``cmd`` to completion (as the image's USER, in its WORKDIR, with its ENV)."""
        return subprocess.run(
            self.run_args(cmd, **kw), capture_output=True, text=True, timeout=timeout_s
        )

    def start(
        self,
        cmd: list[str],
        log: IO[bytes],
        env: dict[str, str] | None = None,
        volumes: dict[str, str] | None = None,
    ) -> subprocess.Popen[bytes]:
        """Start ``cmd`` in the background; its output goes to ``log``."""
        p = subprocess.Popen(
            self.run_args(cmd, env=env, volumes=volumes), stdout=log, stderr=subprocess.STDOUT
        )
        self.procs.append(p)
        return p

    def pids(self) -> list[int]:
        """Processes running in this container's chroots: those whose root is one that a command
        started here ran in (``buildah run`` chroots into a new folder each time)."""
        for p in self.procs:
            if p.poll() is None:
                self.roots |= {_root(pid) for pid in _descendants(p.pid)} - {"/", ""}
        return [pid for pid in _all_pids() if _root(pid) in self.roots]

    def command_pids(self, proc: subprocess.Popen[bytes]) -> list[int]:
        """The command itself (what Docker runs as PID 1): under ``buildah run``, the child of the
        ``buildah-chroot-exec`` wrapper, the first process inside the chroot."""
        inside = [pid for pid in _descendants(proc.pid) if _root(pid) not in ("/", "")]
        self.roots |= {_root(pid) for pid in inside}
        wrappers = {pid for pid in inside if _argv0(pid).endswith("buildah-chroot-exec")}
        found = [pid for pid in inside if _ppid(pid) in wrappers]
        return found or [pid for pid in inside if _ppid(pid) not in inside]

    def stop(self, proc: subprocess.Popen[bytes], timeout_s: float = 30) -> int:
        """What ``docker stop`` does: SIGTERM to the command, SIGKILL after ``timeout_s``.
        Returns the exit status ``buildah run`` reports (the command's)."""
        for pid in self.command_pids(proc) or [proc.pid]:
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        try:
            return proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            for pid in self.pids():
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            proc.kill()
            proc.wait(10)
            return -9


def _all_pids() -> list[int]:
    return [int(d.name) for d in Path("/proc").iterdir() if d.name.isdigit()]


def _root(pid: int) -> str:
    try:
        return os.readlink(f"/proc/{pid}/root")
    except OSError:
        return ""


def _ppid(pid: int) -> int:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return 0


def _argv0(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].decode(errors="replace")
    except OSError:
        return ""


def _descendants(root_pid: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for pid in _all_pids():
        children.setdefault(_ppid(pid), []).append(pid)
    out, todo = [], [root_pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def http(
    method: str,
    url: str,
    body: bytes | None = None,
    headers: dict[str, str] | None = None,
    timeout_s: float = 10,
) -> tuple[int, bytes]:
    req = urllib.request.Request(url, data=body, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=timeout_s) as r:
            return int(r.status), r.read()
    except urllib.error.HTTPError as e:
        return int(e.code), e.read()


def wait_ready(
    base_url: str, proc: subprocess.Popen[bytes], log_path: Path, timeout_s: float
) -> float:
    """Poll ``/v1/ready`` until 200; returns the seconds it took."""
    t0 = time.time()
    while True:
        if proc.poll() is not None:
            raise RuntimeError(f"the server exited ({proc.returncode}):\n{tail(log_path)}")
        try:
            status, _ = http("GET", base_url + "/v1/ready", timeout_s=3)
            if status == 200:
                return time.time() - t0
        except (urllib.error.URLError, OSError):
            pass
        if time.time() - t0 > timeout_s:
            raise RuntimeError(f"/v1/ready not 200 after {timeout_s:.0f} s:\n{tail(log_path)}")
        time.sleep(0.5)


def tail(path: Path, n: int = 4000) -> str:
    return path.read_text(errors="replace")[-n:]


def box_obj(size_m: tuple[float, float, float] = (0.06, 0.05, 0.08)) -> bytes:
    """A closed box (8 vertices, 12 triangles, outward normals) as Wavefront OBJ, in metres."""
    hx, hy, hz = (s / 2 for s in size_m)
    v = [(sx * hx, sy * hy, sz * hz) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    quads = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
    lines = [f"v {x:.4f} {y:.4f} {z:.4f}" for x, y, z in v]
    for a, b, c, d in quads:
        lines += [f"f {a} {b} {c}", f"f {a} {c} {d}"]
    return ("\n".join(lines) + "\n").encode()


def multipart(fields: dict[str, str], files: dict[str, tuple[str, bytes]]) -> tuple[bytes, str]:
    boundary = uuid.uuid4().hex
    out = b""
    for k, v in fields.items():
        out += f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode()
    for k, (filename, data) in files.items():
        out += (
            (
                f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"; filename="{filename}"\r\n'
                "Content-Type: application/octet-stream\r\n\r\n"
            ).encode()
            + data
            + b"\r\n"
        )
    return out + f"--{boundary}--\r\n".encode(), f"multipart/form-data; boundary={boundary}"


def post_mesh(base_url: str, params: dict[str, Any], timeout_s: float = 300) -> tuple[int, Any]:
    body, ctype = multipart({"params": json.dumps(params)}, {"mesh": ("box.obj", box_obj())})
    status, raw = http(
        "POST", base_url + "/v1/grasps", body, {"Content-Type": ctype}, timeout_s=timeout_s
    )
    return status, json.loads(raw)


def with_port(args: list[str], host: str, port: int) -> list[str]:
    """``args`` with the value after ``--host`` / ``--port`` replaced (what ``docker run -p``
    does from outside: the machine is shared, so 8000 may be taken)."""
    out = list(args)
    for flag, value in (("--host", host), ("--port", str(port))):
        if flag in out:
            out[out.index(flag) + 1] = value
    return out


def abridged(answer: dict[str, Any]) -> str:
    grasps = answer.get("grasps", [])
    first = grasps[0] if grasps else {}
    short = {
        k: (f"[{len(v)} values]" if isinstance(v, list) and len(v) > 3 else v)
        for k, v in first.items()
        if k != "hand"
    }
    rest = {k: v for k, v in answer.items() if k != "grasps"}
    return json.dumps({**rest, "grasps": f"{len(grasps)} grasps", "first": short})[:1500]


def say(msg: str) -> None:
    print(f"== smoke: {msg}", file=sys.stderr, flush=True)


def smoke(image: str) -> int:
    cfg = image_config(image)
    entry, cmd = list(cfg.get("Entrypoint") or []), list(cfg.get("Cmd") or [])
    hc = (cfg.get("Healthcheck") or {}).get("Test") or []
    assert entry == ["forcegrasp"] and cmd[:1] == ["serve"], (entry, cmd)
    assert hc[:1] == ["CMD"], f"no HEALTHCHECK CMD in the image config: {hc}"
    assert cfg.get("User") == "forcegrasp", f"image user {cfg.get('User')!r}"
    port = free_port()
    base_url = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory(prefix="forcegrasp-smoke-") as tmp, Container(image) as c:
        log_path = Path(tmp) / "serve.log"
        argv = entry + with_port(cmd, "127.0.0.1", port)
        say(f"start {' '.join(argv)} in {c.name}")
        t0 = time.time()
        with open(log_path, "wb") as log:
            proc = c.start(argv, log)
            ready_s = wait_ready(base_url, proc, log_path, timeout_s=600)
            say(f"/v1/ready 200 after {ready_s:.1f} s")
            t1 = time.time()
            status, answer = post_mesh(base_url, {"n": 2, "seed": 0, "score": True})
            assert status == 200, (status, answer)
            assert len(answer["grasps"]) == 2, answer
            say(
                f"POST /v1/grasps (box.obj, n=2, default method, score) 200 in {time.time() - t1:.1f} s"
            )
            print("post_answer=" + abridged(answer))
            check = [a.replace("127.0.0.1:8000", f"127.0.0.1:{port}") for a in hc[1:]]
            r = c.run(check, timeout_s=60)
            assert r.returncode == 0, f"HEALTHCHECK failed ({r.returncode}): {r.stdout}{r.stderr}"
            say("HEALTHCHECK command exit 0")
            rc = c.stop(proc, timeout_s=30)
            left = c.pids()
            assert rc == 0, f"serve exited {rc} on SIGTERM:\n{tail(log_path)}"
            assert not left, f"processes left in the container after stop: {left}"
            say(f"SIGTERM: serve exited 0 ({time.time() - t0:.1f} s in all), nothing left running")
    return 0


if __name__ == "__main__":
    usage = "usage: local_image.py smoke IMAGE | source-hash"
    if sys.argv[1:2] == ["smoke"] and len(sys.argv) == 3:
        sys.exit(smoke(sys.argv[2]))
    if sys.argv[1:] == ["source-hash"]:
        print(source_hash(Path(__file__).resolve().parent.parent))
        sys.exit(0)
    sys.exit(usage)
