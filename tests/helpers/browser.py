"""A headless Chromium driven over the DevTools protocol for the web UI tests (Debian's
``/usr/bin/chromium``, no browser download): navigate, evaluate, wait for a condition, set or
drop files, go offline, screenshot. Page exceptions are collected so a broken script fails the
test with its message.
"""

from __future__ import annotations

import base64
import json
import shutil
import time
from pathlib import Path
from typing import Any

from paloc.viewer.chromium import Chromium

CHROMIUM = "/usr/bin/chromium"


class PageError(AssertionError):
    pass


class Browser:
    def __init__(self, profile: Path, width: int = 1360, height: int = 900):
        if not shutil.which(CHROMIUM):
            raise FileNotFoundError(f"{CHROMIUM} is missing: apt-get install -y chromium")
        self.chromium = Chromium(profile, width, height, timeout=30.0, binary=CHROMIUM)
        try:
            for domain in ("Page", "Runtime", "Network"):
                self.call(f"{domain}.enable")
        except BaseException:
            self.close()
            raise

    @property
    def events(self) -> list[dict]:
        return self.chromium.page.events

    def call(self, method: str, timeout: float = 90.0, **params: Any) -> dict:
        return self.chromium.page.call(method, timeout=timeout, **params)

    def exceptions(self) -> list[str]:
        return [
            e["params"]["exceptionDetails"].get("exception", {}).get("description")
            or e["params"]["exceptionDetails"].get("text", "")
            for e in self.events
            if e["method"] == "Runtime.exceptionThrown"
        ]

    def eval(self, expression: str) -> Any:
        result = self.call(
            "Runtime.evaluate", expression=expression, awaitPromise=True, returnByValue=True
        )
        if "exceptionDetails" in result:
            raise PageError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def goto(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def wait(self, expression: str, timeout: float = 30.0, what: str = "") -> Any:
        """Poll ``expression`` until it is truthy; the failure names the page's banner."""
        deadline = time.monotonic() + timeout
        probe = f"(() => {{ const v = ({expression}); return v instanceof Node ? true : v; }})()"
        error = None
        while True:
            try:  # an element counts as found (it has no JSON value)
                value = self.eval(probe)
            except PageError as exc:  # e.g. the next document is still loading
                value, error = None, exc
            if value:
                return value
            if time.monotonic() > deadline:
                banner = self.eval("document.getElementById('banner')?.textContent || ''")
                raise PageError(
                    f"timed out waiting for {what or expression}; banner: {banner!r};"
                    f" page exceptions: {self.exceptions()}; last error: {error}"
                )
            time.sleep(0.2)

    def sign_in(self, base_url: str, token: str) -> None:
        """Open the sign-in page and store ``token`` as the web UI keeps a signed-in user's."""
        self.goto(f"{base_url}/#/login")
        self.wait("document.getElementById('login-user')")
        self.eval(f"localStorage.setItem('paloc.token', {json.dumps(token)})")

    def click(self, selector: str) -> None:
        self.eval(f"document.querySelector({json.dumps(selector)}).click()")

    def type(self, selector: str, text: str) -> None:
        self.eval(
            f"(() => {{ const el = document.querySelector({json.dumps(selector)});"
            f" el.value = {json.dumps(text)};"
            " el.dispatchEvent(new Event('input', {bubbles: true})); })()"
        )

    def _node(self, selector: str) -> int:
        root = self.call("DOM.getDocument")["root"]["nodeId"]
        node = self.call("DOM.querySelector", nodeId=root, selector=selector)["nodeId"]
        if not node:
            raise PageError(f"no element {selector}")
        return node

    def set_files(self, selector: str, paths: list[Path]) -> None:
        self.call(
            "DOM.setFileInputFiles", nodeId=self._node(selector), files=[str(p) for p in paths]
        )

    def drop_files(self, selector: str, paths: list[Path]) -> None:
        """A real drag and drop of files onto the element (as from a file manager)."""
        box = self.eval(
            f"(() => {{ const r = document.querySelector({json.dumps(selector)})"
            ".getBoundingClientRect(); return [r.x + r.width / 2,"
            " r.y + r.height / 2]; })()"
        )
        data = {"items": [], "files": [str(p) for p in paths], "dragOperationsMask": 1}
        for kind in ("dragEnter", "dragOver", "drop"):
            self.call("Input.dispatchDragEvent", type=kind, x=box[0], y=box[1], data=data)

    def offline(self, offline: bool) -> None:
        self.call(
            "Network.emulateNetworkConditions",
            offline=offline,
            latency=0,
            downloadThroughput=-1,
            uploadThroughput=-1,
        )

    def throttle_upload(self, bytes_per_s: float) -> None:
        self.call(
            "Network.emulateNetworkConditions",
            offline=False,
            latency=0,
            downloadThroughput=-1,
            uploadThroughput=bytes_per_s,
        )

    def screenshot(self, path: Path | None = None, full_page: bool = False) -> bytes:
        params: dict[str, Any] = {"format": "png"}
        if full_page:
            size = self.call("Page.getLayoutMetrics")["cssContentSize"]
            params.update(
                captureBeyondViewport=True,
                clip={"x": 0, "y": 0, "width": size["width"], "height": size["height"], "scale": 1},
            )
        png = base64.b64decode(self.call("Page.captureScreenshot", timeout=60, **params)["data"])
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(png)
        return png

    def close(self) -> None:
        self.chromium.close()
