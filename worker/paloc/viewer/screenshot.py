"""Screenshot a viewer page in headless Chromium over the DevTools protocol.

Chromium's own ``--screenshot`` flag waits for the page to go idle, which an animated playback
never does (it hangs), so the page is driven over CDP instead: navigate, wait until the WebGL
canvas exists plus a settle time for the software renderer, capture. Uses the websockets client
that viser already depends on; no browser download.
"""

from __future__ import annotations

import base64
import itertools
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path

FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--hide-scrollbars",
)


_CLOSE_NOTIFICATIONS = (
    "document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click())"
)


def find_chromium() -> str | None:
    for name in ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


class CdpSession:
    """Blocking request/response over one page's DevTools websocket; events that arrive in
    between are kept in ``events`` (the web UI tests read page exceptions from them)."""

    def __init__(self, ws_url: str):
        from websockets.sync.client import connect

        self.ws = connect(ws_url, max_size=None)
        self._ids = itertools.count(1)
        self.events: list[dict] = []

    def call(self, method: str, timeout: float = 30.0, **params) -> dict:
        msg_id = next(self._ids)
        self.ws.send(json.dumps({"id": msg_id, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while True:
            reply = json.loads(self.ws.recv(timeout=max(deadline - time.monotonic(), 0.01)))
            if reply.get("id") == msg_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            if "method" in reply:
                self.events.append(reply)

    def close(self) -> None:
        self.ws.close()


def open_page(profile: Path, proc: subprocess.Popen, timeout: float) -> CdpSession:
    """Connect to the first page of a chromium started with ``--remote-debugging-port=0``."""
    port = _devtools_port(profile, proc, timeout)
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
        pages = [t for t in json.load(r) if t.get("type") == "page"]
    return CdpSession(pages[0]["webSocketDebuggerUrl"])


def _devtools_port(profile: Path, proc: subprocess.Popen, timeout: float) -> int:
    marker = profile / "DevToolsActivePort"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"chromium exited with code {proc.returncode}")
        if marker.is_file() and marker.read_text().strip():
            return int(marker.read_text().split()[0])
        time.sleep(0.1)
    raise TimeoutError("chromium did not open its DevTools port")


def screenshot(
    url: str,
    out_path: str | Path,
    width: int = 1280,
    height: int = 800,
    settle: float = 6.0,
    timeout: float = 60.0,
    chromium: str | None = None,
    hide_notifications: bool = True,
    ready: Callable[[bytes], bool] | None = None,
) -> Path:
    """PNG of ``url`` after the page's canvas appeared and ``settle`` seconds passed.

    With ``ready``, captures are repeated (once a second, until ``timeout``) until it accepts
    the PNG bytes: the client fades a scene in while loading, slower on a busy machine.
    """
    chromium = chromium or find_chromium()
    if chromium is None:
        raise FileNotFoundError("no chromium found (apt-get install chromium)")
    out_path = Path(out_path)
    with tempfile.TemporaryDirectory(prefix="paloc-chromium-") as profile:
        cmd = [
            chromium,
            *FLAGS,
            f"--user-data-dir={profile}",
            f"--window-size={width},{height}",
            "--remote-debugging-port=0",
            "about:blank",
        ]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            cdp = open_page(Path(profile), proc, timeout)
            try:
                cdp.call(
                    "Emulation.setDeviceMetricsOverride",
                    width=width,
                    height=height,
                    deviceScaleFactor=1,
                    mobile=False,
                )
                cdp.call("Page.navigate", url=url)
                deadline = time.monotonic() + timeout
                check = "document.querySelector('canvas') !== null"
                while not cdp.call("Runtime.evaluate", expression=check)["result"].get("value"):
                    if time.monotonic() > deadline:
                        raise TimeoutError(f"no canvas on {url} after {timeout:.0f} s")
                    time.sleep(0.25)
                time.sleep(settle)
                if hide_notifications:  # e.g. the "software WebGL" toast over the scene
                    cdp.call("Runtime.evaluate", expression=_CLOSE_NOTIFICATIONS)
                    time.sleep(0.5)
                deadline = time.monotonic() + timeout
                while True:
                    png = base64.b64decode(
                        cdp.call("Page.captureScreenshot", format="png", timeout=timeout)["data"]
                    )
                    if ready is None or ready(png) or time.monotonic() > deadline:
                        break
                    time.sleep(1.0)
            finally:
                cdp.close()
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_bytes(png)
    return out_path
