"""Real sweeps in their real map, with the defaults: three OS1-128 sweeps of a plaza from a
moving vehicle (Ouster's test data), localised in the 155 k-point map made from them.

The map was made in the first sweep's sensor frame, 2 m above the ground, with a blind disc
of 4-5 m under the sensor and the ground in scan rings; its surfaces are 1-2 cm thick. The
start search must place every sweep on its own (from the scan's ground, not a fixed height),
the map factor must use the real surfaces (not skip them), and the run must never certify a
frame the map and the motion disagree on.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from helpers.real_data import JSON, MAP, PCAP, require_real
from paloc.engine.config_loader import load_config
from paloc.engine.initialization import initialise
from paloc.engine.map_factor import MapMatcher
from paloc.engine.pipeline import run
from paloc.engine.prior_map import PriorMap
from paloc.io.map_loader import load_map
from paloc.io.ouster_bag import convert_ouster
from paloc.io.ouster_metadata import OusterMetadata
from paloc.io.ouster_pcap import read_sweeps
from paloc.io.trajectory_io import read_tum


@pytest.fixture(scope="module")
def sweeps():
    require_real()
    return list(read_sweeps(PCAP, OusterMetadata.load(JSON)))


@pytest.fixture(scope="module")
def prior(sweeps):
    cfg = load_config(None, "os1-128").map_factor
    return PriorMap(load_map(MAP).points, cfg.map_voxel, cfg.normal_neighbors)


def test_real_map_surfaces_carry_normals(prior):
    """Relative to the map's own noise (1-2 cm here, 1-2 mm on a TLS map of boxes)."""
    assert 0.005 < prior.noise < 0.03
    assert prior.has_normal.mean() > 0.6


def test_each_real_sweep_is_found_and_matched_on_its_own(sweeps, prior):
    cfg = load_config(None, "os1-128")
    matcher = MapMatcher(prior, cfg.map_factor)
    positions = []
    for scan in sweeps:
        pts = np.asarray(scan.points, float)
        pts = pts[np.linalg.norm(pts, axis=1) > cfg.input.min_range]
        res = initialise(prior, pts, cfg.init)  # no IMU: level, as the map is within 1 deg
        assert res.method == "automatic" and res.fitness > 0.95, res
        assert res.height_source == "scan ground" and 1.8 < res.heights[0] < 2.1
        m = matcher.match(pts, res.T)
        assert m.mode == "full" and m.fitness > 0.95, (m.mode, m.fitness, m.reason)
        assert np.linalg.norm(m.T[:3, 3] - res.T[:3, 3]) < 0.05
        positions.append(m.T[:3, 3])
    positions = np.array(positions)
    assert np.linalg.norm(positions[0]) < 0.03  # the map is in the first sweep's frame
    step = np.diff(positions, axis=0)
    assert np.all((step[:, 0] > 0.15) & (step[:, 0] < 0.3)), step  # the vehicle drives on
    assert np.all(np.abs(step[:, 1:]) < 0.03)


@pytest.mark.slow
def test_the_real_recording_runs_end_to_end(tmp_path, sweeps):
    bag = tmp_path / "real.bag"
    convert_ouster(PCAP, OusterMetadata.load(JSON), bag)
    out = tmp_path / "run"
    run(bag, MAP, out, load_config(None, "os1-128"))
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "finished"
    assert info["initialisation"]["method"] == "automatic"
    assert info["initialisation"]["fitness"] > 0.95
    diag = (out / "diagnostics.csv").read_text().splitlines()
    header = diag[0].split(",")
    rows = [dict(zip(header, line.split(","), strict=False)) for line in diag[1:]]
    assert [r["map_mode"] for r in rows] == ["full"] * len(sweeps)
    assert all(float(r["fitness"]) > 0.95 for r in rows)
    for r in rows:  # certified only where the final pose keeps to its registration
        if r["status"] == "certified":
            assert float(r["final_offset_m"]) <= 0.05
    traj = read_tum(out / "trajectory.tum")
    assert np.linalg.norm(traj.positions[0]) < 0.05
