"""Headless Chromium driven through the DevTools protocol (CDP), for the web review test.

``chromium()`` gives the browser's path or None; :class:`Browser` starts it with a fresh
profile and a DevTools port picked by Chromium itself (``DevToolsActivePort`` in the profile),
opens one page and offers navigate / evaluate / screenshot. Everything stays on 127.0.0.1.
"""

from __future__ import annotations

import base64
import io
import itertools
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np

NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
#: Flags that run the wasm viewer headless on a machine without a GPU.
FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--remote-debugging-address=127.0.0.1",
    "--remote-debugging-port=0",
    "--window-size=1400,900",
)


def chromium() -> str | None:
    """Path of an installed Chromium or Chrome, or None."""
    return next((p for n in NAMES if (p := shutil.which(n))), None)


class Browser:
    """One headless Chromium with one page; use as a context manager."""

    def __init__(self, timeout_s: float = 30.0) -> None:
        exe = chromium()
        if exe is None:
            raise RuntimeError("no Chromium found (apt-get install chromium)")
        self._profile = Path(tempfile.mkdtemp(prefix="evorew-chromium-"))
        self._log = open(self._profile.parent / f"{self._profile.name}.log", "wb")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [exe, *FLAGS, f"--user-data-dir={self._profile}", "about:blank"],
            stdout=subprocess.DEVNULL,
            stderr=self._log,
        )
        self._ids = itertools.count(1)
        self.ws = self._connect(timeout_s)
        self.call("Page.enable")
        self.call("Runtime.enable")

    def _connect(self, timeout_s: float) -> Any:
        from websockets.sync.client import connect

        port_file = self._profile / "DevToolsActivePort"
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and self.proc.poll() is None:
            try:
                port = int(port_file.read_text().split()[0])
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=2) as r:
                    pages = [t for t in json.load(r) if t["type"] == "page"]
                if pages:
                    url = pages[0]["webSocketDebuggerUrl"]
                    return connect(url, max_size=None).__enter__()
            except (OSError, ValueError, IndexError):
                pass
            time.sleep(0.2)
        self.close()
        raise RuntimeError(f"Chromium did not open its DevTools port in {timeout_s} s")

    def call(self, method: str, **params: Any) -> dict:
        """Send one CDP command and return its result (events in between are dropped)."""
        i = next(self._ids)
        self.ws.send(json.dumps({"id": i, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == i:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg["result"]

    def navigate(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page (JSON-serialisable)."""
        res = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return res["result"].get("value")

    def screenshot(self, path: Path | None = None) -> np.ndarray:
        """[H, W, 3] uint8 screenshot of the page (also saved as PNG to ``path``)."""
        from PIL import Image

        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        if path is not None:
            Path(path).write_bytes(data)
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    def close(self) -> None:
        if getattr(self, "ws", None) is not None:
            self.ws.close()
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._log.close()
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
