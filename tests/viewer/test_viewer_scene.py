"""Viewer scene and recording: built from a synthetic run directory written here, then the
``.viser`` file is decoded and its nodes, animation and final state are checked."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from helpers.viewer import (
    BRIDGED,
    LOST,
    PARTIAL,
    SKIPPED,
    synthetic_map,
    trajectory_rgb,
    write_run,
)
from paloc.core.trajectory import Trajectory
from paloc.errors import InputFileError
from paloc.io.trajectory_io import write_tum
from paloc.viewer.scene_geometry import grid_dots, grid_segments


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return write_run(tmp_path_factory.mktemp("viewer"))


@pytest.fixture(scope="module")
def recording(run_dir, tmp_path_factory):
    from paloc.viewer.recording import record_scene
    from paloc.viewer.viser_file import read_viser

    path = record_scene(run_dir, tmp_path_factory.mktemp("rec") / "scene.viser")
    return path, read_viser(path)


def test_load_run_matches_diagnostics_to_poses_by_frame(run_dir):
    from paloc.viewer.run_outputs import load_run

    run = load_run(run_dir)
    assert len(run) == 300 and len(run.odometry) == 300
    assert run.prior_map == run_dir.parent / "prior.pcd"
    assert run.covariance.shape == (300, 6, 6)
    modes = run.diagnostics.mode
    assert (modes[list(PARTIAL)] == "partial").all() and (modes[list(SKIPPED)] == "skipped").all()
    assert (modes == "full").sum() == 300 - len(PARTIAL) - len(SKIPPED)  # frame -1 row ignored
    assert np.isnan(run.diagnostics.ratios[list(SKIPPED)]).all()
    assert run.diagnostics.ratios[130].tolist() == [0.05, 1.0, 0.6]
    assert run.diagnostics.flagged[130] == "x"


def test_load_run_errors_name_the_file(tmp_path, run_dir):
    from paloc.viewer.run_outputs import load_run

    with pytest.raises(InputFileError, match="trajectory.tum"):
        load_run(tmp_path)
    with pytest.raises(InputFileError, match="nowhere.pcd: prior map not found"):
        load_run(run_dir, tmp_path / "nowhere.pcd")


def test_recording_has_every_layer(recording):
    path, rec = recording
    assert path.name == "scene.viser" and path.stat().st_size > 10_000
    assert rec.version == "1.1.1"
    clouds = set(rec.nodes("PointCloudMessage"))
    assert {
        "/prior_map",
        "/assembled_map",
        "/map_factor/full",
        "/map_factor/partial",
        "/map_factor/skipped",
    } <= clouds
    from paloc.viewer.scene import step_blocks

    lines = rec.nodes("LineSegmentsMessage")
    assert "/odometry" in lines and "/grid" in lines and "/grid_cells" in clouds
    # the trajectory in power-of-two blocks of the 100 steps: 100 nodes, never 100 drawn
    blocks = {f"/trajectory/steps_{a:03d}_{a + n:03d}" for a, n in step_blocks(100)}
    assert {name for name in lines if name.startswith("/trajectory/")} == blocks
    assert rec.nodes("BatchedAxesMessage") == ["/poses"]
    assert rec.nodes("BatchedMeshesMessage") == ["/degeneracy"]
    assert "/body" in lines and "/map_axes" in lines  # axes as lines (axes.py)


def test_recording_animates_to_the_last_pose(recording, run_dir):
    from paloc.viewer.run_outputs import load_run

    _, rec = recording
    assert 29.0 < rec.duration < 31.0  # 300 poses at 10 Hz play in real time (+0.5 s hold)
    anim = rec.after(0.0)
    # bounded: body position/orientation per step and the blocks that change (2 on average)
    assert 300 <= len(anim) <= 500
    visible: dict[str, bool] = {}
    body = None
    for _, m in rec.messages:  # replay like the client: the last state wins
        if m["type"] == "SetSceneNodeVisibilityMessage":
            visible[m["name"]] = m["visible"]
        if m["type"] == "SetPositionMessage" and m["name"] == "/body":
            body = m["position"]
    shown = sorted(n for n, v in visible.items() if v and n.startswith("/trajectory/"))
    # the whole trajectory at the end, in three nodes: steps 0-63, 64-95, 96-99
    assert shown == [f"/trajectory/steps_{a}" for a in ("000_064", "064_096", "096_100")]
    last = load_run(run_dir).trajectory.positions[-1]
    np.testing.assert_allclose(body, last, atol=1e-6)
    times = [t for t, _ in rec.messages]
    assert times == sorted(times) and times[-1] < rec.duration


def test_trajectory_segments_carry_the_certification(recording, run_dir):
    from paloc.viewer import palette
    from paloc.viewer.run_outputs import load_run

    rgb = trajectory_rgb(recording[1], load_run(run_dir).trajectory.positions)
    assert len(rgb) == 299  # a colour for every consecutive pose pair
    pose = np.arange(1, 300)  # segment j leads to pose j + 1
    shown = {s: palette.for_lines(c) for s, c in palette.STATUS.items()}
    assert (rgb[np.isin(pose, BRIDGED)] == shown["bridged"]).all()
    assert (rgb[np.isin(pose, LOST)] == shown["lost"]).all()
    other = ~np.isin(pose, [*BRIDGED, *LOST])
    assert (rgb[other] == shown["certified"]).all()


def test_without_a_verdict_the_trajectory_shows_the_map_factor_mode(tmp_path):
    from paloc.viewer import palette
    from paloc.viewer.recording import record_scene
    from paloc.viewer.run_outputs import load_run
    from paloc.viewer.scene_options import SceneOptions
    from paloc.viewer.viser_file import read_viser

    run_dir = write_run(tmp_path, verdict=False)
    rgb = trajectory_rgb(
        read_viser(record_scene(run_dir, tmp_path / "s.viser", options=SceneOptions(max_steps=10))),
        load_run(run_dir).trajectory.positions,
    )
    pose = np.arange(1, 300)
    shown = {m: palette.for_lines(c) for m, c in palette.MODE.items()}
    assert (rgb[np.isin(pose, PARTIAL)] == shown["partial"]).all()
    assert (rgb[np.isin(pose, SKIPPED)] == shown["skipped"]).all()
    other = ~np.isin(pose, [*PARTIAL, *SKIPPED])
    assert (rgb[other] == shown["full"]).all()


def test_missing_prior_map_still_records(tmp_path):
    from paloc.viewer.recording import record_run
    from paloc.viewer.run_outputs import load_run
    from paloc.viewer.scene_options import SceneOptions
    from paloc.viewer.viser_file import read_viser

    run_dir = write_run(tmp_path, n=50, spacing=1.0)
    (tmp_path / "prior.pcd").unlink()
    run = load_run(run_dir)
    assert run.prior_map is None and "prior.pcd" in run.warnings[0]
    record_run(run, tmp_path / "s.viser", SceneOptions(max_steps=5))
    clouds = read_viser(tmp_path / "s.viser").nodes("PointCloudMessage")
    assert "/prior_map" not in clouds and "/assembled_map" in clouds


def test_prior_map_is_float32_and_bounded(run_dir, tmp_path):
    from paloc.viewer.recording import record_scene
    from paloc.viewer.scene_options import SceneOptions
    from paloc.viewer.viser_file import read_viser

    path = record_scene(
        run_dir, tmp_path / "small.viser", options=SceneOptions(max_map_points=2000, max_steps=10)
    )
    rec = read_viser(path)
    prior = next(
        m
        for _, m in rec.messages
        if m.get("name") == "/prior_map" and m["type"] == "PointCloudMessage"
    )
    assert prior["props"]["precision"] == "float32"
    n_points = rec.buffer(prior["props"]["points"]).nbytes // 12
    assert 500 < n_points <= 2000
    # the map is sent once: the animation is the body's pose and the blocks of the trajectory
    # that change (18 visibility toggles over 10 steps), and the current scan's points
    later = rec.after(0.0)
    scan = [m for _, m in later if m.get("name") == "/current_scan"]
    assert len(later) - len(scan) <= 40 and 0 < len(scan) <= 2 * 10


def test_far_coordinates_are_drawn_near_the_origin(tmp_path):
    """UTM-sized coordinates: float32 would round them to ~0.1 m, so the scene is shifted,
    while the error colours still come from float64 distances."""
    from paloc.viewer.recording import record_run
    from paloc.viewer.run_outputs import load_run
    from paloc.viewer.scene_options import SceneOptions
    from paloc.viewer.viser_file import read_viser

    utm = (500_123.0, 4_400_456.0, 30.0)
    run = load_run(write_run(tmp_path, n=100, offset=utm))
    info = record_run(run, tmp_path / "utm.viser", SceneOptions(max_steps=10))
    assert info.stats.origin == (500_100.0, 4_400_500.0, 0.0)
    rec = read_viser(tmp_path / "utm.viser")
    clouds = {m["name"]: m["props"] for _, m in rec.messages if m["type"] == "PointCloudMessage"}
    prior = np.frombuffer(rec.buffer(clouds["/prior_map"]["points"]), np.float32).reshape(-1, 3)
    assert np.abs(prior).max() < 100
    np.testing.assert_allclose(
        prior.min(axis=0), np.array([-20, -15, 0]) + utm - info.stats.origin, atol=1e-3
    )
    rgb = np.frombuffer(rec.buffer(clouds["/assembled_map"]["colors"]), np.uint8).reshape(-1, 3)
    assert rgb[:, 2].max() > 100 and rgb[:, 0].max() > 100  # blue (on the map) to red (0.3 m)
    body = [
        m["position"]
        for _, m in rec.messages
        if m["type"] == "SetPositionMessage" and m["name"] == "/body"
    ][-1]
    np.testing.assert_allclose(body, run.trajectory.positions[-1] - info.stats.origin, atol=1e-6)


def test_recording_is_deterministic(run_dir, recording, tmp_path):
    from paloc.viewer.recording import record_scene

    again = record_scene(run_dir, tmp_path / "again.viser")
    assert again.read_bytes() == recording[0].read_bytes()


def test_ellipsoids_are_flat_along_the_flagged_axis(run_dir):
    from paloc.viewer.ellipsoids import degeneracy_ellipsoids
    from paloc.viewer.run_outputs import load_run

    run = load_run(run_dir)
    ell = degeneracy_ellipsoids(run, radius=1.0, max_count=1000)
    assert len(ell) == 300 - len(SKIPPED)  # skipped frames have no analysis
    assert not np.isin(ell.index, list(SKIPPED)).any()
    partial = np.isin(ell.index, list(PARTIAL))
    np.testing.assert_allclose(ell.scales[partial], [[0.08, 1.0, 0.6]] * partial.sum())
    np.testing.assert_allclose(ell.scales[~partial], [[0.8, 1.0, 0.6]] * (~partial).sum())
    assert (ell.colors[partial] != ell.colors[~partial][0]).any(axis=1).all()
    np.testing.assert_allclose(ell.wxyzs, run.trajectory.quaternions_wxyz[ell.index])
    assert len(degeneracy_ellipsoids(run, radius=1.0, max_count=50)) == 50


def test_error_colors_go_from_blue_on_the_map_to_red_off_it():
    from paloc.viewer.error_colors import distances_to, error_colors

    ref = synthetic_map(0.25)
    pts = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.1], [1.0, 1.0, 0.5]])
    np.testing.assert_allclose(distances_to(ref, pts, 0.2), [0.0, 0.1, 0.2], atol=1e-9)
    rgb = error_colors(ref, pts, 0.2).astype(int)
    assert rgb[0, 2] > 150 and rgb[0, 2] > 2 * rgb[0, 0]  # blue
    assert rgb[2, 0] > 150 and rgb[2, 0] > 4 * rgb[2, 2]  # red
    assert rgb[1, 1] > 200  # mid-range is green-ish on turbo


def test_bounded_downsample_keeps_the_bound():
    from paloc.viewer.downsample import bounded_downsample

    pts = synthetic_map(0.05)  # ~0.5 M points
    out, voxel = bounded_downsample(pts, 20_000)
    assert 5_000 < len(out) <= 20_000 and voxel > 0.05
    same, voxel0 = bounded_downsample(pts[:100], 20_000)
    assert same is not None and len(same) == 100 and voxel0 == 0.0


def test_client_dir_holds_the_prebuilt_viewer():
    from paloc.viewer.client import client_dir, playback_url

    index = client_dir() / "index.html"
    assert index.stat().st_size > 100_000
    assert b"<html" in index.read_bytes()[:2000].lower()
    assert playback_url("/viewer/", "/api/runs/7/scene.viser") == (
        "/viewer/index.html?playbackPath=/api/runs/7/scene.viser"
    )


def test_read_viser_rejects_other_files(tmp_path):
    from paloc.viewer.viser_file import read_viser

    bad = tmp_path / "x.viser"
    bad.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00not zstd at all")
    with pytest.raises(InputFileError, match="x.viser"):
        read_viser(bad)


def test_empty_assembled_map_is_a_warning_not_a_failure(tmp_path):
    from paloc.viewer.run_outputs import load_run

    run_dir = write_run(tmp_path, n=20, spacing=1.0)
    (run_dir / "map.pcd").write_text(
        "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\nHEIGHT 1\n"
        "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n"
    )
    run = load_run(run_dir)
    assert run.assembled_map is None and "map.pcd" in run.warnings[0]


def test_mode_colors():
    from paloc.viewer import palette

    modes = np.array(["full", "partial", "skipped", "disabled", ""], dtype=object)
    rgb = palette.mode_colors(modes)
    assert rgb.dtype == np.uint8 and rgb.shape == (5, 3)
    assert [tuple(c) for c in rgb] == [
        palette.MODE["full"],
        palette.MODE["partial"],
        palette.MODE["skipped"],
        palette.MODE["skipped"],
        palette.MODE["full"],
    ]


def test_a_scored_slam_trajectory_and_map_are_coloured_by_their_error(run_dir, tmp_path):
    """A SLAM result that drifts along the loop: the error grows, and so does the colour on
    both trajectories (blue first, red last); its map is off by the same drift."""
    from paloc.io.map_loader import load_map
    from paloc.viewer import palette
    from paloc.viewer.recording import record_run
    from paloc.viewer.run_outputs import load_run
    from paloc.viewer.scene_options import SceneOptions
    from paloc.viewer.slam_overlay import score_slam
    from paloc.viewer.viser_file import read_viser

    run = load_run(run_dir)
    gt = run.trajectory
    drift = np.column_stack([np.linspace(0, 0.5, len(gt)), np.zeros((len(gt), 2))])
    write_tum(
        tmp_path / "slam.tum", Trajectory(gt.timestamps, gt.positions + drift, gt.quaternions)
    )
    prior = load_map(run.prior_map).points
    slam_map = prior[::5] + np.array([0.0, 0.0, 0.1])  # the ground 0.1 m above the prior
    overlay = score_slam(gt, tmp_path / "slam.tum", "none", slam_map=slam_map, prior_points=prior)
    assert len(overlay.errors) == len(gt)
    np.testing.assert_allclose(overlay.errors, drift[:, 0], atol=1e-6)
    path = tmp_path / "slam.viser"
    info = record_run(run, path, SceneOptions(max_steps=10), prior_points=prior, slam=overlay)
    rec = read_viser(path)
    lines = {m["name"]: m["props"] for _, m in rec.messages if m["type"] == "LineSegmentsMessage"}
    slam_rgb = (
        np.frombuffer(rec.buffer(lines["/slam/trajectory"]["colors"]), np.uint8)
        .reshape(-1, 2, 3)[:, 0]
        .astype(int)
    )
    assert slam_rgb[0, 2] > slam_rgb[0, 0] and slam_rgb[-1, 0] > slam_rgb[-1, 2]  # blue .. red
    gt_rgb = trajectory_rgb(rec, gt.positions)  # the ground truth takes the same colours
    np.testing.assert_array_equal(gt_rgb, slam_rgb)
    clouds = {m["name"]: m["props"] for _, m in rec.messages if m["type"] == "PointCloudMessage"}
    map_rgb = np.frombuffer(rec.buffer(clouds["/slam/map"]["colors"]), np.uint8).reshape(-1, 3)
    map_xyz = np.frombuffer(rec.buffer(clouds["/slam/map"]["points"]), np.float32).reshape(-1, 3)
    ground = map_xyz[:, 2] < 0.15
    want = palette.turbo(np.array([0.1 / overlay.map_clip]))[0]  # mid-scale: green-cyan
    assert ground.mean() > 0.5
    assert (np.abs(map_rgb[ground].astype(int) - want).max(axis=1) <= 3).all()
    assert info.stats.slam_map_points > 0
    script = next(m["source"] for _, m in rec.messages if m["type"] == "RunJavascriptMessage")
    assert "ATE RMSE" in script and "SLAM map: distance to prior map (ACC)" in script


def test_level_of_detail_keeps_the_budget_and_is_densest_near_the_trajectory():
    from scipy.spatial import cKDTree

    from paloc.viewer.lod import lod_downsample

    pts = synthetic_map(0.05)  # ~0.5 M points over 40 x 30 m
    anchors = np.array([[-15.0, 0.0, 1.0], [-12.0, 0.0, 1.0]])  # a trajectory at one end
    out, info = lod_downsample(pts, anchors, 20_000, radius=5.0)
    assert 5_000 < len(out) <= 20_000 and info.voxel > 0.05
    assert sum(info.ring_points) == len(out) and len(info.ring_points) == 3
    d, _ = cKDTree(anchors).query(out)
    # points per square metre of ground near the trajectory vs far from it
    ground = np.abs(out[:, 2]) < 1e-6
    near = ground & (d < 5.0)
    far = ground & (d > 15.0)
    near_area = np.pi * 5.0**2 / 2 + 3.0 * 10.0  # roughly: two discs around the anchors
    assert near.sum() / near_area > 3 * far.sum() / (40 * 30 - 3 * near_area)
    same, info0 = lod_downsample(pts[:100], anchors, 20_000, radius=5.0)
    assert len(same) == 100 and info0.voxel == 0.0


def test_the_legend_panel_is_rebuilt_not_appended_and_escapes_text():
    from paloc.viewer.legend import PANEL_ID, Entry, Legend

    legend = Legend("Run <1>")
    legend.section("trajectory", [Entry("certified", "certified (3 frames)", "#3fb56b")])
    html = legend.html()
    assert "Run &lt;1&gt;" in html and 'data-key="certified"' in html
    assert 'data-color="#3fb56b"' in html
    script = legend.script()
    assert f'getElementById("{PANEL_ID}")' in script and "innerHTML" in script
    assert "appendChild(panel)" in script.split("if (!panel)")[1].split("}")[0]
    assert "- certified (3 frames) `#3fb56b`" in legend.markdown()


def test_any_drawn_prefix_of_the_trajectory_is_a_few_nodes():
    from paloc.viewer.scene import prefix_blocks, step_blocks

    blocks = set(step_blocks(100))
    for done in range(101):
        tiles = prefix_blocks(done)
        covered = [s for a, n in tiles for s in range(a, a + n)]
        assert covered == list(range(done))  # in order, no overlap, no gap
        assert len(tiles) <= 7 and set(tiles) <= blocks
    assert len(blocks) == 100 and prefix_blocks(100) == [(0, 64), (64, 32), (96, 4)]


def _sent_clouds(path) -> dict[str, tuple[np.ndarray, bool]]:
    """Point clouds a client is sent at the start of a recording: name -> (points, visible)."""
    from paloc.viewer.viser_file import read_viser

    rec = read_viser(path)
    clouds: dict[str, tuple[np.ndarray, bool]] = {}
    for t, m in rec.messages:
        if t > 0.0:
            break
        if m["type"] == "PointCloudMessage":
            pts = np.frombuffer(rec.buffer(m["props"]["points"]), np.float32).reshape(-1, 3)
            clouds[m["name"]] = (pts, True)
        elif m["type"] == "SetSceneNodeVisibilityMessage" and m["name"] in clouds:
            clouds[m["name"]] = (clouds[m["name"]][0], m["visible"])
    return clouds


def test_the_map_sent_fits_the_point_budget_and_the_whole_map_stays_reachable(tmp_path):
    from paloc.viewer.offline_server import offline_server
    from paloc.viewer.recording import record_run
    from paloc.viewer.run_outputs import load_run
    from paloc.viewer.scene import RunScene, SceneOptions

    prior = synthetic_map(0.05)  # ~0.6 M points over 40 x 30 m
    run = load_run(write_run(tmp_path, n=120, spacing=1.0))
    options = SceneOptions(max_map_points=8_000, max_detail_points=40_000, max_steps=10)
    record_run(run, tmp_path / "scene.viser", options, prior_points=prior)
    clouds = _sent_clouds(tmp_path / "scene.viser")
    shown, visible = clouds["/prior_map"]
    assert visible and 2_000 < len(shown) <= 8_000
    detail, detail_visible = clouds["/prior_map_detail"]
    assert not detail_visible and len(shown) < len(detail) <= 40_000
    drawn = sum(len(p) for name, (p, v) in clouds.items() if v and name.startswith("/prior"))
    assert drawn <= 8_000  # what software WebGL draws at start: the budget

    # on request, every map point around the view is sent at its full resolution
    with offline_server() as server:
        scene = RunScene(server, run, SceneOptions(max_map_points=8_000), prior)
        assert scene.detail_near(np.array([5.0, 0.0, 0.0]), radius=3.0) > 0
        sent = scene.detail_near(np.array([-5.0, 1.0, 0.0]), radius=3.0)  # replaces the first
        serializer = server.get_scene_serializer()
        (tmp_path / "near.viser").write_bytes(serializer.serialize())
    clouds = _sent_clouds(tmp_path / "near.viser")
    want = prior[np.hypot(prior[:, 0] + 5.0, prior[:, 1] - 1.0) <= 3.0]
    near, near_visible = clouds["/prior_map_near"]
    assert near_visible and sent == len(near) == len(want) > 10_000
    np.testing.assert_allclose(np.sort(near, axis=0), np.sort(want, axis=0), atol=1e-5)
    assert [name for name in clouds if name.startswith("/prior_map_near")] == ["/prior_map_near"]
    with offline_server() as server:  # bounded all the same: the detail budget
        scene = RunScene(server, run, SceneOptions(max_detail_points=2_000), prior)
        assert 500 < scene.detail_near(np.zeros(3), radius=10.0) <= 2_000


def test_the_grid_draws_sections_as_lines_and_cells_as_dots():

    centre, size = np.array([5.0, 0.0]), np.array([30.0, 20.0])
    _, sections = grid_segments(centre, size, -1.0)
    dots = grid_dots(centre, size, -1.0)
    assert len(sections) == 4 + 3  # x = -10, 0, 10, 20; y = -10, 0, 10
    assert len(dots) == (31 - 4) * (21 - 3)  # every 1 m crossing off the section lines
    assert dots.dtype == np.float32 and (dots[:, 2] == -1.0).all()
    assert (np.abs(np.round(dots[:, :2]) - dots[:, :2]) < 1e-6).all()
    assert not (np.round(dots[:, :2]) % 10 == 0).any()


def test_a_large_site_gets_coarser_grid_cells_and_the_legend_says_so():
    """A point costs software WebGL the same whatever its size, so the grid keeps to
    MAX_DOTS dots: 1 m cells on a room or a yard, 2 m or 5 m beyond, none on a campus."""
    from paloc.viewer.grid import MAX_DOTS, cell_size
    from paloc.viewer.scene_legend import grid_words

    centre = np.zeros(2)
    assert cell_size(centre, np.array([30.0, 20.0])) == 1.0
    assert cell_size(centre, np.array([70.0, 50.0])) == 2.0
    assert cell_size(centre, np.array([150.0, 100.0])) == 5.0
    assert cell_size(centre, np.array([400.0, 300.0])) is None
    for size in ([70.0, 50.0], [150.0, 100.0]):
        cell = cell_size(centre, np.array(size))
        assert 0 < len(grid_dots(centre, np.array(size), 0.0, cell)) <= MAX_DOTS
    assert grid_words(2.0) == "dots every 2 m, lines every 10 m"
    assert grid_words(None) == "lines every 10 m"


def test_axes_are_three_coloured_lines_that_move_with_the_pose(recording):
    """The body's axes and the map's are line segments (viser's frame mesh costs software
    WebGL as much as a thousand points): x red, y green, z blue, from the node's origin."""
    from paloc.viewer import palette

    _, rec = recording
    for name in ("/body", "/map_axes"):
        m = next(m for _, m in rec.messages if m.get("name") == name)
        assert m["type"] == "LineSegmentsMessage"
        ends = np.frombuffer(rec.buffer(m["props"]["points"]), np.float32).reshape(3, 2, 3)
        assert (ends[:, 0] == 0).all()
        length = ends[:, 1].max()
        np.testing.assert_allclose(ends[:, 1], length * np.eye(3))
        colours = np.frombuffer(rec.buffer(m["props"]["colors"]), np.uint8).reshape(3, 2, 3)
        np.testing.assert_array_equal(colours[:, 0], palette.for_lines(np.array(palette.AXES)))
    moves = [m for _, m in rec.messages if m["type"] == "SetPositionMessage"]
    assert sum(m["name"] == "/body" for m in moves) > 10


def test_sparse_map_levels_seen_from_afar_get_larger_points():
    from paloc.viewer.scene_geometry import MAP_POINT_SIZE, map_point_size

    assert map_point_size(0.05) == pytest.approx(0.02)  # 40 % of the spacing
    assert map_point_size(0.001) == MAP_POINT_SIZE[0]
    assert map_point_size(0.2, view_distance=9.0) == MAP_POINT_SIZE[1]  # a room: 5 cm at most
    yard = map_point_size(0.8, view_distance=42.0)  # a yard's coarse level, seen from 42 m
    assert yard == pytest.approx(0.105)  # ~2.7 px where the camera looks
    assert map_point_size(0.1, view_distance=42.0) == pytest.approx(0.04)  # dense: as before


def test_the_current_scan_follows_the_frame_and_lies_on_the_map(run_dir, recording):
    """The run's own scans (scans.npz), placed at the generated poses, on the prior map: the
    recording moves the overlay at each step to the latest sampled frame."""
    from scipy.spatial import cKDTree

    from helpers.viewer import SCAN_EVERY
    from paloc.io.map_loader import load_map
    from paloc.viewer.run_outputs import load_run

    run = load_run(run_dir)
    assert run.scans is not None and list(run.scans.frames) == list(range(0, 300, SCAN_EVERY))
    assert run.scans.at(45)[0] == 40 and run.scans.at(299)[0] == 290
    prior = cKDTree(load_map(run.prior_map).points)
    kinds = ("PointCloudMessage", "SceneNodeUpdateMessage")
    updates = [
        (t, m)
        for t, m in recording[1].messages
        if m.get("name") == "/current_scan" and m["type"] in kinds
    ]
    assert len(updates) >= 10  # one per step that reaches a new sampled frame
    last = updates[-1][1]
    raw = last["props"]["points"] if "props" in last else last["updates"]["points"]
    placed = np.frombuffer(recording[1].buffer(raw), np.float32).reshape(-1, 3)
    assert prior.query(placed)[0].max() < 1e-3  # on the map, at pose 290
    far = np.linalg.norm(placed - run.trajectory.positions[290], axis=1)
    assert far.max() < 6.0 + 1e-3  # the scan of frame 290, not of another one


def test_a_broken_scans_file_is_named(run_dir, tmp_path):
    import shutil

    from paloc.viewer.run_outputs import load_run

    bad = tmp_path / "run"
    shutil.copytree(run_dir, bad)
    np.savez(bad / "scans.npz", frames=np.array([5, 3]), offsets=np.array([0, 1, 2]),
             points=np.zeros((2, 3), np.float32))  # fmt: skip
    with pytest.raises(InputFileError, match="scans.npz"):
        load_run(bad)


def test_the_current_scan_keeps_under_the_ceiling(run_dir):
    import viser

    from paloc.viewer.run_outputs import load_run
    from paloc.viewer.scene import RunScene
    from paloc.viewer.scene_options import SceneOptions

    run = load_run(run_dir)
    server = viser.ViserServer(port=0, verbose=False)
    try:
        scene = RunScene(server, run, SceneOptions(ceiling=0.5, max_steps=10))
        scene.show_until(150)
        assert scene.scan.frame == 150
        top = run.trajectory.positions[:, 2].max() + 0.5 - scene.origin[2]
        shown = np.asarray(scene.scan.handle.points)
        assert shown[:, 2].max() <= top + 1e-5 and shown[:, 2].min() < top - 1.0  # walls cut
    finally:
        server.stop()
