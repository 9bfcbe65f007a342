"""A minimal Chrome DevTools Protocol driver for Debian's headless Chromium.

Just what the viewer test needs: start ``chromium`` with a fresh profile and a DevTools port,
attach to its page over a WebSocket (the ``websockets`` package uvicorn already brings), then
navigate, evaluate JavaScript, click and take screenshots. No browser downloads, no Node.
"""

from __future__ import annotations

import base64
import contextlib
import itertools
import json
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
from websockets.sync.client import ClientConnection, connect

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--no-default-browser-check",
    # WebGL on the CPU (SwiftShader): headless with --disable-gpu has no GPU to draw with
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
)
INSTALL_HINT = (
    "Debian's chromium is needed for the browser test: "
    "apt-get update && apt-get install -y chromium"
)


def find_chromium() -> str | None:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return None


class Browser:
    """One headless Chromium process and a CDP session on its first page."""

    def __init__(self, binary: str, *, width: int = 1600, height: int = 1000) -> None:
        self.profile = Path(tempfile.mkdtemp(prefix="roverpath-chromium-"))
        self.process = subprocess.Popen(
            [
                binary,
                *CHROMIUM_FLAGS,
                f"--user-data-dir={self.profile}",
                "--remote-debugging-port=0",
                f"--window-size={width},{height}",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            start_new_session=True,
        )
        self._ids = itertools.count(1)
        self._owner = True  # this object started the process (a tab from open_tab does not)
        self.port = 0
        self.ws: ClientConnection = self._attach()
        self._width, self._height = width, height
        self.send("Page.enable")
        self.send("Runtime.enable")
        self.resize(width, height)

    def resize(self, width: int, height: int) -> None:
        self.send(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
        )

    def _attach(self, timeout_s: float = 30.0) -> ClientConnection:
        assert self.process.stderr is not None
        deadline = time.monotonic() + timeout_s
        port = None
        lines = []
        while port is None and time.monotonic() < deadline:
            line = self.process.stderr.readline().decode(errors="replace")
            if not line and self.process.poll() is not None:
                break
            lines.append(line)
            found = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line)
            if found:
                port = int(found.group(1))
        if port is None:
            raise RuntimeError("chromium did not open its DevTools port:\n" + "".join(lines[-20:]))
        self.port = port
        # keep reading stderr so chromium never blocks on a full pipe
        import threading

        threading.Thread(target=self._drain, daemon=True).start()
        while time.monotonic() < deadline:
            pages = httpx.get(f"http://127.0.0.1:{port}/json/list", timeout=5).json()
            page = next((p for p in pages if p.get("type") == "page"), None)
            if page:
                return connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=10)
            time.sleep(0.1)
        raise RuntimeError("chromium opened no page")

    def open_tab(self) -> Browser:
        """A second tab of the same browser, with its own CDP session."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        pages = httpx.get(f"http://127.0.0.1:{self.port}/json/list", timeout=5).json()
        page = next(p for p in pages if p.get("id") == target)
        tab = object.__new__(Browser)
        tab.profile, tab.process, tab.port = self.profile, self.process, self.port
        tab._ids = itertools.count(1)
        tab._owner = False
        tab._width, tab._height = self._width, self._height
        tab.ws = connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=10)
        tab.send("Page.enable")
        tab.send("Runtime.enable")
        tab.resize(self._width, self._height)
        return tab

    def _drain(self) -> None:
        assert self.process.stderr is not None
        for _ in iter(self.process.stderr.readline, b""):
            pass

    def send(self, method: str, params: dict[str, Any] | None = None, timeout_s: float = 60) -> Any:
        message_id = next(self._ids)
        self.ws.send(json.dumps({"id": message_id, "method": method, "params": params or {}}))
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"CDP {method} got no answer in {timeout_s} s")
            message = json.loads(self.ws.recv(timeout=remaining))
            if message.get("id") == message_id:
                if "error" in message:
                    raise RuntimeError(f"CDP {method}: {message['error']}")
                return message.get("result", {})

    def navigate(self, url: str, timeout_s: float = 60.0, *, lands_on: str | None = None) -> None:
        """Go to ``url`` and wait until its document (or, when ``url`` redirects, the document
        of ``lands_on``) has loaded (Page.navigate answers before that, and a script run
        meanwhile would still see the previous page)."""
        self.send("Page.navigate", {"url": url})
        landing = lands_on or url
        self.wait_for(
            f"location.href.startsWith({landing!r}) && document.readyState === 'complete'",
            timeout_s,
            f"{url} to load",
        )

    def evaluate(self, expression: str) -> Any:
        result = self.send(
            "Runtime.evaluate",
            {"expression": expression, "returnByValue": True, "awaitPromise": True},
        )
        if "exceptionDetails" in result:
            raise RuntimeError(f"JavaScript failed: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout_s: float = 60.0, what: str = "") -> Any:
        """Poll a JavaScript expression until it is truthy; its value."""
        deadline = time.monotonic() + timeout_s
        value = None
        while time.monotonic() < deadline:
            value = self.evaluate(expression)
            if value:
                return value
            time.sleep(0.25)
        raise TimeoutError(f"waited {timeout_s:g} s for {what or expression} (last: {value!r})")

    def set_files(self, selector: str, paths: list[Path]) -> None:
        """Put files into the ``<input type=file>`` that ``selector`` finds, as a person would
        through the file dialog (the input's change event fires)."""
        found = self.send(
            "Runtime.evaluate", {"expression": f"document.querySelector({selector!r})"}
        )["result"]
        if "objectId" not in found:
            raise RuntimeError(f"no element matches {selector!r}")
        self.send(
            "DOM.setFileInputFiles",
            {"files": [str(p) for p in paths], "objectId": found["objectId"]},
        )

    def type_text(self, text: str) -> None:
        """Type ``text`` into the focused element (input events fire as for a keyboard)."""
        self.send("Input.insertText", {"text": text})

    def click_at(self, x: float, y: float) -> None:
        for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
            self.send(
                "Input.dispatchMouseEvent",
                {"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1},
            )

    def screenshot(self, path: Path, clip: tuple[int, int, int, int] | None = None) -> Path:
        """A PNG of the page, or of the ``clip`` (x, y, width, height) CSS pixels of it."""
        params: dict[str, Any] = {"format": "png"}
        if clip is not None:
            x, y, w, h = clip
            params["clip"] = {"x": x, "y": y, "width": w, "height": h, "scale": 1}
        data = self.send("Page.captureScreenshot", params)["data"]
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(base64.b64decode(data))
        return path

    def close(self) -> None:
        with contextlib.suppress(Exception):
            if not self._owner:
                self.send("Page.close", timeout_s=5)
            self.ws.close()
        if not self._owner:
            return
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=5)
        shutil.rmtree(self.profile, ignore_errors=True)
