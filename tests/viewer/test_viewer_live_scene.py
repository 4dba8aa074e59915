"""The live scene of a running run (``paloc.viewer.live_scene``): a static recording with the
map, the grid, the trajectory so far in the tracking state's colours, the current frame, the
legend and the script that polls the run; it builds before the first frame too."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from paloc.engine.live import LiveTrajectory
from paloc.viewer import palette
from paloc.viewer.live_scene import live_recording, live_segments
from paloc.viewer.viser_file import read_viser


def _document(tmp_path, n: int = 30, offset=(0.0, 0.0, 0.0)) -> dict:
    live = LiveTrajectory(tmp_path)
    live.begin(100)
    trust = []
    for k in range(n):
        T = np.eye(4)
        T[:3, 3] = np.array([0.2 * k, 0.0, 1.0]) + offset
        trust.append(SimpleNamespace(trusted=not 10 <= k < 15, state="tracking"))
        live.add(float(k), T, trust)
    return live.document(trust)


def _recording(data: bytes, tmp_path):  # type: ignore[no-untyped-def]
    path = tmp_path / "live.viser"
    path.write_bytes(data)
    return read_viser(path)


def _messages(data: bytes, tmp_path) -> list[dict]:
    return [m for _, m in _recording(data, tmp_path).messages]


def test_segments_take_the_colour_of_the_frame_they_end_at(tmp_path):
    doc = _document(tmp_path)
    segments, colours = live_segments(doc, np.zeros(3))
    assert segments.shape == colours.shape == (29, 2, 3)
    assert np.allclose(segments[0], [[0, 0, 1], [0.2, 0, 1]])
    bridged = palette.for_lines(palette.STATUS["bridged"])
    ends = np.arange(1, 30)
    assert (colours[(ends >= 10) & (ends < 15)] == bridged).all()
    assert (colours[ends < 10] == palette.for_lines(palette.STATUS["certified"])).all()


def test_live_recording_holds_map_trajectory_marker_legend_and_script(tmp_path):
    doc = _document(tmp_path, offset=(500_000.0, 5_000_000.0, 0.0))  # UTM-like
    rng = np.random.default_rng(0)
    prior = rng.uniform([-5, -5, 0], [10, 5, 6], (5000, 3)) + [500_000.0, 5_000_000.0, 0.0]
    data = live_recording(prior, doc, "/scenes/3/live.json?expires=1&sig=ab", ceiling=1.0)
    rec = _recording(data, tmp_path)
    assert rec.duration == 0.0  # a static scene: the client plays it once, no loop
    messages = [m for _, m in rec.messages]
    names = {m.get("name") for m in messages}
    assert {"/prior_map", "/grid", "/live/trajectory", "/live/current"} <= names
    cloud = next(m for m in messages if m.get("name") == "/prior_map")
    points = np.frombuffer(rec.buffer(cloud["props"]["points"]), np.float32).reshape(-1, 3)
    assert np.abs(points).max() < 100  # drawn near a local origin, not at UTM coordinates
    assert points[:, 2].max() <= 2.0 + 1e-3  # under the ceiling: 1 m above the highest pose
    scripts = [m["source"] for m in messages if m.get("type") == "RunJavascriptMessage"]
    assert any("paloc-legend" in s for s in scripts)
    live = next(s for s in scripts if "__palocLive" in s)
    assert "/scenes/3/live.json?expires=1&sig=ab" in live and "500000.0" in live


def test_live_recording_before_the_first_frame(tmp_path):
    prior = np.random.default_rng(1).uniform(-5, 5, (2000, 3))
    messages = _messages(live_recording(prior, None, "/x"), tmp_path)
    names = {m.get("name") for m in messages}
    assert "/live/current" in names and "/live/trajectory" not in names
    messages = _messages(live_recording(None, None, "/x"), tmp_path)  # no map either
    assert "/grid" in {m.get("name") for m in messages}


def _look_at(data: bytes, tmp_path) -> np.ndarray:
    messages = _messages(data, tmp_path)
    return np.array(next(m["look_at"] for m in messages if m["type"] == "SetCameraLookAtMessage"))


def test_an_early_run_is_framed_with_the_map_around_it(tmp_path):
    """A big map, two frames in a corner: the camera looks at the corner, not the map's
    middle; a long trajectory so far is framed alone."""
    prior = np.random.default_rng(2).uniform([-200, -200, 0], [200, 200, 3], (20000, 3))
    early = _document(tmp_path, n=2, offset=(150.0, 150.0, 0.0))
    look = _look_at(live_recording(prior, early, "/x"), tmp_path)
    assert np.linalg.norm(look[:2] - [150.0, 150.0]) < 25
    long = _document(tmp_path, n=300, offset=(-100.0, 0.0, 0.0))  # x from -100 to -40
    look = _look_at(live_recording(prior, long, "/x"), tmp_path)
    assert np.allclose(look[:2], [-70.1, 0.0], atol=0.5)
