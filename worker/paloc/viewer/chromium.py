"""A headless Chromium driven over the DevTools protocol, ended whole before its profile goes.

Chromium forks a zygote, a GPU process and renderers that go on writing the profile for a
moment after the browser process has exited; removing the profile then fails with "Directory
not empty" (more often the busier the machine). So Chromium starts in a process group of its
own and ``close()`` ends the whole group and waits until none of it is left before the profile
is removed. Debian's ``chromium`` with SwiftShader; no browser download.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request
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


class Chromium:
    """One headless Chromium at ``width`` x ``height`` with its first page open over CDP
    (``page``). Without ``profile`` the profile is a temporary directory, removed on close."""

    def __init__(
        self,
        profile: Path | None = None,
        width: int = 1280,
        height: int = 800,
        timeout: float = 60.0,
        binary: str | None = None,
    ):
        binary = binary or find_chromium()
        if binary is None:
            raise FileNotFoundError("no chromium found (apt-get install chromium)")
        self._own_profile = profile is None
        if profile is None:
            profile = Path(tempfile.mkdtemp(prefix="paloc-chromium-"))
        self.profile = profile
        self.profile.mkdir(parents=True, exist_ok=True)
        self.proc = subprocess.Popen(
            [
                binary,
                *FLAGS,
                f"--user-data-dir={self.profile}",
                f"--window-size={width},{height}",
                "--remote-debugging-port=0",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # its own process group: close() ends all of it
        )
        self._page: CdpSession | None = None
        try:
            self._page = _open_first_page(self.profile, self.proc, timeout)
            self.page.call(
                "Emulation.setDeviceMetricsOverride",
                width=width,
                height=height,
                deviceScaleFactor=1,
                mobile=False,
            )
        except BaseException:
            self.close()
            raise

    @property
    def page(self) -> CdpSession:
        if self._page is None:
            raise RuntimeError("chromium is closed")
        return self._page

    def close(self, timeout: float = 10.0) -> None:
        if self._page is not None:
            with contextlib.suppress(Exception):  # the browser may already be gone
                self._page.close()
            self._page = None
        _end_group(self.proc, timeout)
        if self._own_profile:
            shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _open_first_page(profile: Path, proc: subprocess.Popen, timeout: float) -> CdpSession:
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


def _end_group(proc: subprocess.Popen, timeout: float) -> None:
    """SIGTERM to the whole process group, SIGKILL to whatever is left after ``timeout``;
    returns once no live process of the group remains."""
    group = proc.pid  # start_new_session: the group's id is the leader's pid
    for sig, wait_s in ((signal.SIGTERM, timeout), (signal.SIGKILL, timeout)):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(group, sig)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            if proc.poll() is not None and not _group_members(group):
                return
            time.sleep(0.05)
    proc.wait()


def _group_members(group: int) -> list[int]:
    """Live (not zombie) processes in ``group``, read from /proc: a zombie writes nothing and
    whoever adopted it may never reap it, so it does not count."""
    members = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # exited while we looked
            continue
        if fields[0] != "Z" and int(fields[2]) == group:
            members.append(int(stat.parent.name))
    return members


def print_to_pdf(url: str, out: str | Path, timeout: float = 120.0) -> Path:
    """``url`` printed to PDF by Chromium's own print (A4, the page's print styles)."""
    import base64

    out = Path(out)
    with Chromium(timeout=timeout) as browser:
        browser.page.call("Page.enable")
        browser.page.call("Page.navigate", url=url)
        deadline = time.monotonic() + timeout
        ready = "document.readyState === 'complete'"
        while not browser.page.call("Runtime.evaluate", expression=ready)["result"].get("value"):
            if time.monotonic() > deadline:
                raise TimeoutError(f"{url} did not load in {timeout:.0f} s")
            time.sleep(0.1)
        pdf = browser.page.call(
            "Page.printToPDF", timeout=timeout, preferCSSPageSize=True, printBackground=True
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(base64.b64decode(pdf["data"]))
    return out
