"""A real headless browser for the viewer tests: Debian's ``chromium`` driven over the DevTools
protocol (``websockets``, no browser download, no driver).

WebGL runs on SwiftShader (software), so the tests see what a user's GPU would draw. ``Chromium``
starts one browser on a free loopback port; ``Page`` navigates, evaluates JavaScript, sets file
inputs, drags the mouse and takes PNG screenshots.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest


class BrowserError(RuntimeError):
    pass


class Page:
    """One tab, over its DevTools websocket."""

    def __init__(self, ws_url: str, width: int, height: int) -> None:
        from websockets.sync.client import connect

        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(
            connect(ws_url, max_size=None, open_timeout=20, proxy=None, ping_interval=None)
        )
        self._id = 0
        self.width, self.height = width, height
        self.call("Page.enable")
        self.call("Runtime.enable")
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=width, height=height, deviceScaleFactor=1, mobile=False,
        )  # fmt: skip
        self.console: list[str] = []

    def call(self, method: str, timeout: float = 60.0, **params: Any) -> dict[str, Any]:
        self._id += 1
        mid = self._id
        self.ws.send(json.dumps({"id": mid, "method": method, "params": params}))
        deadline = time.time() + timeout
        while True:
            left = deadline - time.time()
            if left <= 0:
                raise BrowserError(f"{method}: no answer in {timeout} s")
            msg = json.loads(self.ws.recv(timeout=left))
            if msg.get("method") == "Runtime.consoleAPICalled":
                args = msg["params"].get("args", [])
                self.console.append(
                    " ".join(str(a.get("value", a.get("description"))) for a in args)
                )
            elif msg.get("method") == "Runtime.exceptionThrown":
                self.console.append(json.dumps(msg["params"].get("exceptionDetails", {}))[:500])
            if msg.get("id") == mid:
                if "error" in msg:
                    raise BrowserError(f"{method}: {msg['error']}")
                return msg.get("result", {})  # type: ignore[no-any-return]

    def navigate(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def eval(self, expression: str, timeout: float = 60.0) -> Any:
        r = self.call(
            "Runtime.evaluate", timeout=timeout, expression=expression,
            returnByValue=True, awaitPromise=True,
        )  # fmt: skip
        if "exceptionDetails" in r:
            raise BrowserError(f"{expression}: {r['exceptionDetails']}")
        return r.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout: float = 60.0) -> Any:
        """Poll ``expression`` until it is truthy; its value."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            try:
                v = self.eval(expression)
            except BrowserError:
                v = None
            if v:
                return v
            time.sleep(0.2)
        raise BrowserError(f"timed out waiting for {expression}; console: {self.console[-10:]}")

    def set_file(self, selector: str, path: Path) -> None:
        root = self.call("DOM.getDocument")["root"]["nodeId"]
        node = self.call("DOM.querySelector", nodeId=root, selector=selector)["nodeId"]
        if not node:
            raise BrowserError(f"no element {selector}")
        self.call("DOM.setFileInputFiles", files=[str(path)], nodeId=node)

    def drag(self, x0: float, y0: float, x1: float, y1: float, steps: int = 8) -> None:
        """A left-button mouse drag (what turns the view)."""
        self.call("Input.dispatchMouseEvent", type="mouseMoved", x=x0, y=y0)
        self.call(
            "Input.dispatchMouseEvent", type="mousePressed", x=x0, y=y0, button="left",
            buttons=1, clickCount=1,
        )  # fmt: skip
        for k in range(1, steps + 1):
            x, y = x0 + (x1 - x0) * k / steps, y0 + (y1 - y0) * k / steps
            self.call(
                "Input.dispatchMouseEvent", type="mouseMoved", x=x, y=y, button="left", buttons=1
            )
        self.call(
            "Input.dispatchMouseEvent", type="mouseReleased", x=x1, y=y1, button="left",
            buttons=0, clickCount=1,
        )  # fmt: skip

    def screenshot(self, path: Path | None = None) -> np.ndarray:
        """The page as an (H, W, 3) float array in [0, 1] (also written to ``path``)."""
        from matplotlib.image import imread

        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        if path is not None:
            path.write_bytes(png)
        return np.asarray(imread(io.BytesIO(png), format="png"))[..., :3].astype(np.float64)

    def close(self) -> None:
        self._stack.close()


class Chromium:
    """``chromium --headless`` with remote debugging on a free loopback port."""

    def __init__(self, workdir: Path) -> None:
        binary = shutil.which("chromium") or shutil.which("chromium-browser")
        if binary is None:
            why = "chromium is not installed (apt-get install chromium; .ci/run does)"
            if os.environ.get("CI"):
                pytest.fail(why)
            pytest.skip(why)
        profile = workdir / "chromium-profile"
        profile.mkdir(parents=True, exist_ok=True)
        self.log_path = workdir / "chromium.log"
        self._log = open(self.log_path, "ab")
        cmd = [
            binary, "--headless", "--no-sandbox", "--no-first-run", "--no-default-browser-check",
            "--disable-extensions", "--disable-background-networking", "--disable-sync",
            "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--hide-scrollbars",
            "--remote-debugging-address=127.0.0.1", "--remote-debugging-port=0",
            f"--user-data-dir={profile}", "about:blank",
        ]  # fmt: skip
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT)
        port_file = profile / "DevToolsActivePort"
        deadline = time.time() + 30
        while not port_file.is_file() or not port_file.read_text().strip():
            if self.proc.poll() is not None or time.time() > deadline:
                self.stop()
                raise BrowserError("chromium did not start:\n" + self.tail())
            time.sleep(0.1)
        self.port = int(port_file.read_text().split()[0])

    def new_page(self, width: int = 1200, height: int = 750) -> Page:
        r = httpx.put(f"http://127.0.0.1:{self.port}/json/new?about:blank", timeout=10)
        r.raise_for_status()
        return Page(r.json()["webSocketDebuggerUrl"], width, height)

    def tail(self, n: int = 40) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()


# ------------------------------------------------------------------------------------ the pixels


def skin(img: np.ndarray) -> np.ndarray:
    """(H, W) True where a pixel has the hand's hue (shaded skin: red > green > blue)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > 0.35) & (r - b > 0.12) & (r >= g) & (g - b > 0.04)


def blue(img: np.ndarray) -> np.ndarray:
    """(H, W) True where a pixel has the object's hue (shaded steel blue)."""
    r, b = img[..., 0], img[..., 2]
    return (b - r > 0.12) & (b > 0.3)


def share_matching(img: np.ndarray, points: list[list[float]], mask: np.ndarray) -> float:
    """The share of ``points`` (CSS pixels x, y) where ``mask`` holds (3x3 neighbourhood vote)."""
    if not points:
        return 0.0
    hits = 0
    h, w = mask.shape
    for x, y in points:
        xi, yi = int(round(x)), int(round(y))
        win = mask[max(0, yi - 1) : min(h, yi + 2), max(0, xi - 1) : min(w, xi + 2)]
        hits += bool(win.mean() >= 0.5)
    return hits / len(points)
