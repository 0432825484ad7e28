"""Headless Chromium driven over WebDriver (Debian's chromium and chromium-driver), loopback only.

A small client of the W3C WebDriver protocol (plain HTTP to ``chromedriver`` on
127.0.0.1): open a page, run a script, take a screenshot. Every wait is bounded.
Chromium draws WebGL in software (SwiftShader), there being no GPU.
"""

from __future__ import annotations

import base64
import io
import json
import shutil
import socket
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"

#: Flags that keep Chromium off the network but for the page it is sent to, and let it
#: draw WebGL without a GPU.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Chromium:
    """One headless Chromium window of ``width`` x ``height`` CSS px; a context manager."""

    def __init__(self, width: int = 900, height: int = 700, timeout: float = 30.0) -> None:
        for program in (CHROMIUM, CHROMEDRIVER):
            if not Path(program).exists():
                raise RuntimeError(
                    f"{program} is missing: ./quickstart test installs Debian's chromium and "
                    "chromium-driver"
                )
        self.timeout = timeout
        self._profile = tempfile.mkdtemp(prefix="vtt-chromium-")
        port = free_port()
        self._base = f"http://127.0.0.1:{port}"
        self._driver = subprocess.Popen(
            [CHROMEDRIVER, f"--port={port}", "--allowed-ips=127.0.0.1"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            self._wait_ready()
            args = [*CHROMIUM_FLAGS, f"--user-data-dir={self._profile}"]
            args.append(f"--window-size={width},{height}")
            capabilities = {
                "browserName": "chrome",
                "goog:chromeOptions": {"binary": CHROMIUM, "args": args},
            }
            answer = self._call("POST", "/session", {"capabilities": {"alwaysMatch": capabilities}})
            self._session = f"/session/{answer['sessionId']}"
        except BaseException:
            self._driver.kill()
            self._driver.wait(10)
            raise

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            try:
                if self._call("GET", "/status").get("ready"):
                    return
            except OSError:
                pass
            time.sleep(0.1)
        raise TimeoutError(f"chromedriver did not start within {self.timeout} s")

    def _call(self, method: str, path: str, body: dict | None = None) -> dict:
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(self._base + path, data=data, method=method)
        request.add_header("Content-Type", "application/json")
        with urllib.request.urlopen(request, timeout=self.timeout) as response:
            return json.loads(response.read())["value"] or {}

    def open(self, url: str) -> None:
        self._call("POST", f"{self._session}/url", {"url": url})

    def run(self, script: str):
        """The value of JavaScript ``script`` (a function body) in the page."""
        answer = self._call("POST", f"{self._session}/execute/sync", {"script": script, "args": []})
        return answer

    def screenshot(self) -> np.ndarray:
        """The page as RGB, shape (height, width, 3), uint8."""
        import imageio.v3 as iio

        encoded = self._call("GET", f"{self._session}/screenshot")
        image = iio.imread(io.BytesIO(base64.b64decode(encoded)))
        return np.asarray(image)[..., :3]

    def close(self) -> None:
        try:
            self._call("DELETE", self._session)
        except OSError:
            pass
        finally:
            self._driver.terminate()
            try:
                self._driver.wait(10)
            except subprocess.TimeoutExpired:
                self._driver.kill()
                self._driver.wait(10)
            shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
