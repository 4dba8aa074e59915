"""The trajectory so far (``live.json``) that a viewer following a running run polls: written
at most once per interval, atomically, in the map's frame, with each frame's tracking state
read again at every write; read back by ``read_live``; removed when the outputs are committed
or aborted."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np

from paloc.engine.live import (
    LIVE_FILE,
    TAIL_OVERLAP,
    LiveTrajectory,
    frame_state,
    live_tail,
    read_live,
    read_live_text,
)
from paloc.engine.outputs import OutputWriter


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def pose(x: float, yaw: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[0, 3] = x
    return T


def test_frame_state_names_what_the_tracking_knew():
    assert frame_state(True, "tracking") == "registered"
    assert frame_state(False, "tracking") == "bridging"
    assert frame_state(False, "bridging") == "bridging"
    assert frame_state(False, "lost") == "lost"


def test_writes_at_most_once_per_interval_and_reads_back(tmp_path):
    clock = Clock()
    shift = np.array([1000.0, 2000.0, 0.0])

    def to_map(T: np.ndarray) -> np.ndarray:
        out = T.copy()
        out[:, :3, 3] += shift
        return out

    live = LiveTrajectory(tmp_path, to_map, every_s=1.0, clock=clock)
    live.begin(total=10)
    trust = []
    for k in range(5):
        clock.now = 0.3 * k  # writes at 0.0 and 1.2 s
        trust.append(SimpleNamespace(trusted=k != 3, state="tracking"))
        live.add(100.0 + 0.1 * k, pose(0.5 * k, yaw=0.1 * k), trust)
        if k == 3:
            assert read_live(tmp_path / LIVE_FILE)["frames"] == 1  # not rewritten at 0.9 s
    doc = read_live(tmp_path / LIVE_FILE)
    assert doc["frames"] == 5 and doc["frames_total"] == 10 and doc["pass"] == 1
    assert doc["stage"] == "tracking"
    assert doc["t"] == [100.0, 100.1, 100.2, 100.3, 100.4]
    assert np.allclose(doc["xyz"], [[1000.0 + 0.5 * k, 2000.0, 0.0] for k in range(5)])
    yaw = 0.1 * np.arange(5)
    assert np.allclose(doc["wxyz"], np.column_stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw,
                                                      np.sin(yaw / 2)]), atol=1e-5)  # fmt: skip
    assert doc["state"] == ["registered"] * 3 + ["bridging", "registered"]
    # a gap that closes changes earlier frames' states: the next write has them
    trust[3].state = "lost"
    live.write(trust, stage="smoothing")
    doc = read_live(tmp_path / LIVE_FILE)
    assert doc["state"][3] == "lost" and doc["stage"] == "smoothing"
    assert [p.name for p in tmp_path.iterdir()] == [LIVE_FILE]  # no temporary file left
    assert json.loads(read_live_text(tmp_path / LIVE_FILE)) == doc  # passed on as written
    # a new tracking pass starts over
    live.begin(total=10)
    live.add(100.0, pose(0.0), trust[:1])
    doc = read_live(tmp_path / LIVE_FILE)
    assert doc["pass"] == 2 and doc["frames"] == 1


def test_read_live_refuses_what_is_not_a_live_document(tmp_path):
    path = tmp_path / LIVE_FILE
    assert read_live(path) is None
    path.write_text("{half")
    assert read_live(path) is None and read_live_text(path) is None
    path.write_text('{"format":"paloc-live/1","frames":')  # cut short
    assert read_live(path) is None and read_live_text(path) is None
    path.write_text(json.dumps({"format": "something else"}))
    assert read_live(path) is None
    path.write_text(json.dumps([1, 2]))
    assert read_live(path) is None


def test_committed_or_aborted_outputs_leave_no_live_file(tmp_path):
    for end in ("commit", "abort"):
        out = tmp_path / end
        writer = OutputWriter(out)
        live = LiveTrajectory(out)
        live.begin()
        live.add(0.0, np.eye(4), [SimpleNamespace(trusted=True, state="tracking")])
        assert (out / LIVE_FILE).exists()
        getattr(writer, end)({"status": "finished"})
        assert not (out / LIVE_FILE).exists()
        assert json.loads((out / "run.json").read_text())["status"] == "finished"
    # a stale live file of an earlier run in the same directory goes too
    (tmp_path / "commit" / LIVE_FILE).write_text("{}")
    OutputWriter(tmp_path / "commit")
    assert not (tmp_path / "commit" / LIVE_FILE).exists()


def test_quaternions_keep_their_sign_from_frame_to_frame(tmp_path):
    live = LiveTrajectory(tmp_path, every_s=0.0)
    live.begin()
    trust = []
    for yaw in np.linspace(0.0, 3 * np.pi, 12):  # w = cos(yaw / 2) changes sign on the way
        trust.append(SimpleNamespace(trusted=True, state="tracking"))
        live.add(float(yaw), pose(0.0, yaw), trust)
    q = np.array(read_live(tmp_path / LIVE_FILE)["wxyz"])
    assert q[0, 0] == 1.0 and (np.einsum("ij,ij->i", q[1:], q[:-1]) > 0).all()
    assert np.allclose(np.abs(q[:, 3]), np.abs(np.sin(np.linspace(0.0, 3 * np.pi, 12) / 2)),
                       atol=1e-5)  # fmt: skip


def test_a_viewer_that_has_frames_gets_only_the_rest(tmp_path):
    live = LiveTrajectory(tmp_path, lambda T: T, every_s=0.0, clock=Clock())
    live.begin(total=400)
    trust = []
    for k in range(300):
        trust.append(SimpleNamespace(trusted=True, state="tracking"))
        live.add(100.0 + 0.1 * k, pose(0.1 * k), trust)
    text = read_live_text(tmp_path / LIVE_FILE)
    whole = json.loads(text)
    tail = json.loads(live_tail(text, after=250, passes=1))
    start = 250 - TAIL_OVERLAP
    assert tail["from"] == start and tail["frames"] == 300
    for key in ("t", "xyz", "wxyz", "state"):
        assert tail[key] == whole[key][start:]
    # merged as the live scene merges it: the whole document again
    assert whole["xyz"][:start] + tail["xyz"] == whole["xyz"]
    # another pass, or more frames than there are: the whole document
    assert json.loads(live_tail(text, after=250, passes=2))["from"] == 0
    assert json.loads(live_tail(text, after=301, passes=1))["xyz"] == whole["xyz"]
    assert len(live_tail(text, after=300, passes=1)) < len(text) / 2
