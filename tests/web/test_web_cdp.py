"""The browser driver of the web UI tests (``helpers.browser``) checked on a data: URL."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from helpers.browser import Browser, PageError


@pytest.mark.browser
def test_driver_reports_values_and_page_errors(tmp_path: Path) -> None:
    browser = Browser(tmp_path / "profile")
    try:
        html = "<p id=x>hi</p><script>setTimeout(() => { throw new Error('boom'); }, 50)</script>"
        browser.goto("data:text/html," + html)
        assert browser.wait("document.getElementById('x')?.textContent") == "hi"
        time.sleep(0.5)
        browser.eval("1")  # drain the events that arrived meanwhile
        assert any("boom" in text for text in browser.exceptions())
        with pytest.raises(PageError, match="timed out"):
            browser.wait("false", timeout=0.5)
    finally:
        browser.close()
