"""Screenshot a viewer page in headless Chromium over the DevTools protocol.

Chromium's own ``--screenshot`` flag waits for the page to go idle, which an animated playback
never does (it hangs), so the page is driven over CDP instead: navigate, wait until the WebGL
canvas exists plus a settle time for the software renderer, capture.
"""

from __future__ import annotations

import base64
import time
from collections.abc import Callable
from pathlib import Path

from paloc.viewer.chromium import Chromium

_CLOSE_NOTIFICATIONS = (
    "document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click())"
)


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
    out_path = Path(out_path)
    with Chromium(width=width, height=height, timeout=timeout, binary=chromium) as browser:
        cdp = browser.page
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
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_bytes(png)
    return out_path
