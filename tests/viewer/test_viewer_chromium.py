"""Chromium ends whole: after ``close()`` none of its processes is left and its temporary
profile is gone (renderers that outlive the browser process kept writing the profile, so its
removal failed with "Directory not empty")."""

from __future__ import annotations

import pytest

from paloc.viewer.chromium import Chromium, _group_members

pytestmark = pytest.mark.browser


def test_close_ends_every_chromium_process_and_removes_the_profile() -> None:
    browser = Chromium(width=640, height=480)
    group, profile = browser.proc.pid, browser.profile
    browser.page.call("Page.navigate", url="data:text/html,<canvas></canvas>")
    assert len(_group_members(group)) >= 2  # the browser and at least one helper process
    browser.close()
    assert _group_members(group) == []
    assert browser.proc.returncode is not None
    assert not profile.exists()


def test_a_given_profile_is_kept(tmp_path) -> None:
    with Chromium(tmp_path / "profile", width=640, height=480) as browser:
        group = browser.proc.pid
    assert _group_members(group) == []
    assert (tmp_path / "profile").is_dir()
