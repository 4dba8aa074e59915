"""The quality verdict on synthetic frames: what is certified, bridged or lost, and why."""

from __future__ import annotations

import numpy as np
import pytest

from paloc.engine.config import EngineConfig
from paloc.engine.prior_map import PriorMap
from paloc.engine.quality import FrameTrust, certify, measured_offset, observed_directions, scan_fit


def _room() -> np.ndarray:
    """Points on the floor, ceiling and four walls of a 10 x 8 x 3 m room, plus two boxes
    (without them the room's symmetry leaves nothing to check against)."""
    rng = np.random.default_rng(0)
    g = np.linspace(0, 1, 60)
    u, v = np.meshgrid(g, g)
    u, v = u.ravel(), v.ravel()
    faces = [
        np.column_stack([10 * u, 8 * v, 0 * u]),
        np.column_stack([10 * u, 8 * v, 0 * u + 3]),
        np.column_stack([0 * u, 8 * u, 3 * v]),
        np.column_stack([0 * u + 10, 8 * u, 3 * v]),
        np.column_stack([10 * u, 0 * u, 3 * v]),
        np.column_stack([10 * u, 0 * u + 8, 3 * v]),
        np.column_stack([2 + 0 * u, 2 + u, v]),
        np.column_stack([2 + u, 2 + 0 * u, v]),
        np.column_stack([7 + u, 5 + 0 * u, 1.5 * v]),
        np.column_stack([7 + 0 * u, 5 + u, 1.5 * v]),
    ]
    return np.vstack(faces) + rng.normal(0, 0.002, (len(faces) * len(u), 3))


@pytest.fixture(scope="module")
def prior():
    return PriorMap(_room(), 0.1)


def _pose(x, y, yaw=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [x, y, 1.5]
    return T


def _scan(prior, T, n=400):
    """Map points around the sensor, in its body frame (a perfect scan at pose T)."""
    pts = prior.points[np.linalg.norm(prior.points - T[:3, 3], axis=1) < 6]
    pts = pts[np.linspace(0, len(pts) - 1, n).astype(int)]
    return ((pts - T[:3, 3]) @ T[:3, :3]).astype(np.float32)


def _frames(prior, poses, trusted=None, states=None):
    out = []
    for k, T in enumerate(poses):
        ok = True if trusted is None else trusted[k]
        state = "tracking" if states is None else states[k]
        pts = _scan(prior, T)
        fit = scan_fit(prior, pts, T, 0.3) if ok else float("nan")
        why, failure = ("", "") if ok else ("fitness 0.20 < 0.50", "fitness")
        frame = FrameTrust(0.1 * k, ok, state, why, failure, pts, fit)
        if ok:  # registered where it is, measured in every direction
            frame.registered = T
            frame.observed = observed_directions(np.eye(6) * 1e6, 3.0, 0.01)
        out.append(frame)
    return out


def _cov(n, sigma=0.005):
    return np.tile(np.eye(6) * sigma**2, (n, 1, 1))


def test_the_check_at_the_final_pose_measures_fit_and_offset(prior):
    T = _pose(4.0, 3.0, 0.3)
    pts = _scan(prior, T)
    perfect = scan_fit(prior, pts, T, 0.3)
    assert perfect > 0.85  # points at corners and edges have no planar neighbour
    far = T.copy()
    far[:3, 3] += [0.5, -0.4, 0.0]
    assert scan_fit(prior, pts, far, 0.3) < perfect - 0.2
    off = T.copy()  # 9 cm and 1 degree: the fit hardly sees it, the offset does
    off[:3, 3] += [0.08, -0.05, 0.0]
    off[:3, :3] = _pose(0, 0, 0.32)[:3, :3]
    # measured in every direction: the whole offset counts
    every = observed_directions(np.eye(6) * 1e6, 3.0, 0.01)
    trans, rot = measured_offset(T, every, off, 3.0)
    assert trans == pytest.approx(np.hypot(0.08, 0.05), rel=0.02) and rot == pytest.approx(0.02)
    # a corridor factor that does not measure x (information 1e2 there: sigma 10 cm)
    info = np.diag([1e6, 1e6, 1e6, 1e2, 1e6, 1e6])
    trans, _ = measured_offset(T, observed_directions(info, 3.0, 0.01), off, 3.0)
    along_x = abs((np.linalg.inv(T) @ off)[0, 3])
    assert trans == pytest.approx(np.sqrt(np.hypot(0.08, 0.05) ** 2 - along_x**2), abs=2e-3)


def test_a_clean_run_passes(prior):
    poses = [_pose(3 + 0.1 * k, 3.0, 0.01 * k) for k in range(30)]
    q = certify(prior, _frames(prior, poses), np.array(poses), _cov(30), EngineConfig())
    assert q.status == ["certified"] * 30
    assert q.summary["verdict"] == "pass" and q.summary["certified_coverage"] == 1.0
    assert q.summary["segments"] == []


def test_short_gaps_stay_certified_and_long_ones_are_bridged(prior):
    poses = [_pose(3 + 0.1 * k, 3.0) for k in range(40)]
    trusted = [True] * 40
    trusted[5:8] = [False] * 3  # 0.4 s between trusted frames: within max_gap (0.5 s)
    trusted[20:30] = [False] * 10  # 1.1 s: bridged
    q = certify(prior, _frames(prior, poses, trusted), np.array(poses), _cov(40), EngineConfig())
    assert q.status[5:8] == ["certified"] * 3
    assert q.status[20:30] == ["bridged"] * 10 and "fitness 0.20" in q.reasons[20]
    s = q.summary
    assert s["frames"] == {"certified": 30, "bridged": 10, "lost": 0}
    assert s["verdict"] == "fail"  # 75 % < the 90 % a degraded run needs
    assert s["segments"] == [
        {
            "status": "bridged",
            "frames": [20, 29],
            "t": [2.0, pytest.approx(2.9)],
            "seconds": 1.0,
            "reason": q.reasons[20],
        }
    ]


def test_a_final_pose_off_its_registration_is_not_certified(prior):
    poses = [_pose(3 + 0.1 * k, 3.0) for k in range(50)]
    frames = _frames(prior, poses)
    final = np.array(poses)
    final[10:12, :3, 3] += [0.0, 0.12, 0.0]  # the smoother moved two frames 12 cm aside
    q = certify(prior, frames, final, _cov(50), EngineConfig())
    assert q.status[10:12] == ["bridged", "bridged"] and "off its registration" in q.reasons[10]
    assert q.status.count("certified") == 48
    assert q.summary["verdict"] == "degraded"  # 96 %: above 90, below 99


def test_lost_states_and_a_large_sigma_are_not_certified(prior):
    poses = [_pose(3 + 0.02 * k, 3.0) for k in range(200)]
    states = ["tracking"] * 200
    states[50] = "lost"
    cov = _cov(200)
    cov[100, 3, 3] = 0.05**2  # 5 cm along x: more than max_sigma (3 cm)
    trusted = [s != "lost" for s in states]
    q = certify(prior, _frames(prior, poses, trusted, states), np.array(poses), cov, EngineConfig())
    assert q.status[50] == "lost" and q.status[100] == "bridged"
    assert "sigma 5.0 cm" in q.reasons[100]
    assert q.summary["verdict"] == "pass"  # 99 % certified, gaps of 0.1 s
    strict = EngineConfig.model_validate({"quality": {"pass_coverage": 0.995}})
    q = certify(prior, _frames(prior, poses, trusted, states), np.array(poses), cov, strict)
    assert q.summary["verdict"] == "degraded"
    assert q.summary["reasons"] == ["certified coverage 99.0 % < 99.5 %"]


def test_a_run_that_ended_early_fails_whatever_it_certified(prior):
    poses = [_pose(3 + 0.1 * k, 3.0) for k in range(20)]
    q = certify(
        prior, _frames(prior, poses), np.array(poses), _cov(20), EngineConfig(), "frame 20: x"
    )
    assert q.summary["verdict"] == "fail" and q.summary["reasons"] == ["frame 20: x"]
