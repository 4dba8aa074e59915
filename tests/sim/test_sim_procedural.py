"""Procedural worlds: drawn ranges, closed walls, map changes, people, glass, route and motion,
determinism, the CLI."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from helpers.imu import integrate_rk4
from paloc.sim.lidar_models import MODELS
from paloc.sim.procedural.building import build_building
from paloc.sim.procedural.changes import apply_changes
from paloc.sim.procedural.layout import GAP, draw_floor_plan
from paloc.sim.procedural.raycast import WorldRaycaster
from paloc.sim.procedural.sensors import IMU_RATES, STIM300, draw_sensors
from paloc.sim.procedural.world import make_scene, prepare_procedural, resolve_config
from paloc.sim.simulate import SimConfig, simulate_sequence

SEEDS = range(50)


def _cfg(**kw) -> SimConfig:
    return SimConfig(world="procedural", **kw)


def _first_seed(pred, seeds=range(40)) -> int:
    for s in seeds:
        if pred(s):
            return s
    raise AssertionError("no seed in range has the property")


# --------------------------------------------------------------------------------------------
# drawn ranges (layout and sensors only: no raycasting)
# --------------------------------------------------------------------------------------------
def test_floor_plans_stay_in_their_ranges():
    kinds = {"car_park": 0, "platform": 0, "long": 0, "stub": 0}
    for seed in SEEDS:
        plan = draw_floor_plan(seed)
        assert 3 <= len(plan.rooms) <= 8
        for r in plan.rooms:
            lo, hi = (20.0, 32.0) if r.kind == "car_park" else (4.0, 25.0)
            assert lo - 1e-6 <= r.rect.w <= hi + 1e-6 and lo - 1e-6 <= r.rect.h <= hi + 1e-6
            top = 6.0 if r.platform is None else max(6.0, r.platform.rise + 2.5)
            assert 2.5 <= r.height <= top + 1e-6
            if r.platform is not None:
                assert 0.5 <= r.platform.rise <= 4.0
                assert r.height >= r.platform.rise + 2.5 - 1e-6
                kinds["platform"] += 1
            if r.kind == "car_park":
                g = r.grid
                assert len(g.xs) >= 2 and len(g.ys) >= 2 and g.aisles_x and g.aisles_y
                assert np.allclose(np.diff(g.xs), g.xs[1] - g.xs[0])  # a regular grid
                kinds["car_park"] += 1
        for c in plan.corridors:
            assert 5.0 - 1e-6 <= c.length <= 40.0 + 1e-6, c.length
            assert 1.6 - 1e-6 <= c.width <= 3.5 + 1e-6
            joined = [plan.rooms[i].height for i in c.rooms if i is not None]
            assert 2.3 - 1e-6 <= c.height <= min(joined) + 1e-6
            for a, b in c.featureless:
                assert c.u0 - 1e-6 <= a < b <= c.u1 + 1e-6
            kinds["stub"] += None in c.rooms
        if plan.long_corridor is not None:
            c = plan.corridors[plan.long_corridor]
            assert c.length >= 20.0 and c.fully_featureless and None not in c.rooms
            kinds["long"] += 1
        rects = [(("room", r.id), r.rect) for r in plan.rooms]
        rects += [(("corr", c.id), c.rect) for c in plan.corridors]
        joins = {(("corr", c.id), ("room", i)) for c in plan.corridors for i in c.rooms}
        for i, (ka, a) in enumerate(rects):  # unrelated rectangles keep their distance
            for kb, b in rects[i + 1 :]:
                if (ka, kb) not in joins and (kb, ka) not in joins:
                    assert a.gap(b) >= GAP - 1e-6, (seed, ka, kb)
    assert all(v >= 5 for v in kinds.values()), kinds


def test_sensor_draws_cover_every_model_and_stay_in_range():
    seen = {"lidar": set(), "platform": set(), "imu_rate": set()}
    grades = []
    for seed in SEEDS:
        d = draw_sensors(seed)
        seen["lidar"].add(d["lidar"])
        seen["platform"].add(d["platform"])
        seen["imu_rate"].add(d["imu_rate"])
        assert 60.0 <= d["seconds"] <= 180.0
        assert d["imu_rate"] in IMU_RATES
        assert 0.01 <= d["range_noise"] <= 0.03 and 0.0 <= d["dropout"] <= 0.03
        if d["lidar"].startswith("os1"):
            assert d["columns"] in (512, 1024) and (d["lidar"] != "os1-128" or d["columns"] == 512)
        else:
            assert d["columns"] is None
        g = d["_grade"]
        grades.append(g)
        assert 1.0 <= g <= 5.0
        assert d["gyro_noise_density"] == pytest.approx(STIM300["gyro_noise_density"] * g, 1e-4)
        assert np.all(np.abs(d["extrinsic_rpy_deg"]) <= 3.0)
        assert np.all(np.abs(d["extrinsic_xyz"][:2]) <= 0.08) and d["extrinsic_xyz"][2] >= 0.02
    assert seen["lidar"] == set(MODELS) and seen["platform"] == {"handheld", "quadruped"}
    assert seen["imu_rate"] == set(IMU_RATES)
    assert min(grades) < 1.5 and max(grades) > 3.5  # tactical to consumer grade


def test_unset_values_come_from_the_seed_and_overrides_win():
    base, drawn = resolve_config(_cfg(seed=7))
    assert base.lidar == drawn["lidar"] and base.seconds == drawn["seconds"]
    assert base.imu_rate == drawn["imu_rate"] and base.range_noise == drawn["range_noise"]
    lo, hi = {"handheld": (0.8, 1.6), "quadruped": (0.4, 1.0)}[base.platform]
    assert lo <= base.speed <= hi
    other = "vlp16" if base.lidar != "vlp16" else "hesai"
    over, _ = resolve_config(_cfg(seed=7, lidar=other, seconds=12.0, platform="quadruped"))
    assert (over.lidar, over.seconds, over.platform) == (other, 12.0, "quadruped")
    assert over.imu_rate == base.imu_rate and over.range_noise == base.range_noise
    assert over.extrinsic_xyz == base.extrinsic_xyz and 0.4 <= over.speed <= 1.0
    with pytest.raises(ValueError):
        SimConfig(scene="mcr", rooms=3)  # room counts are for procedural worlds
    with pytest.raises(ValueError):
        _cfg(seed=1, seconds=3.0)
    with pytest.raises(ValueError):
        _cfg(seed=1, scene="campus")  # a procedural world has no scene


# --------------------------------------------------------------------------------------------
# static world
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 5, 10, 11])
def test_walls_are_closed(seed):
    """Rays from inside escape only through glass, and never see a wall's outer face."""
    bld = build_building(seed, changes=apply_changes)
    rc = WorldRaycaster(make_scene(bld, None, []), "world", 0.0, 0, 0)
    rng = np.random.default_rng(seed)
    pts = []
    for v in bld.plan.rooms + bld.plan.corridors:
        r, h = v.rect, v.height
        n = 500
        pts.append(np.column_stack([rng.uniform(r.x0 + 0.05, r.x1 - 0.05, n),
                                    rng.uniform(r.y0 + 0.05, r.y1 - 0.05, n),
                                    rng.uniform(0.05, h - 0.05, n)]))  # fmt: skip
    P = np.vstack(pts)
    d = rng.normal(size=P.shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    hit = rc.opaque.cast(P, d)
    t_glass = rc.glass.cast(P, d)["t_hit"] if rc.glass is not None else np.full(len(P), np.inf)
    escaped = ~np.isfinite(hit["t_hit"])
    assert np.all(np.isfinite(t_glass[escaped])), "a ray left the building through a gap"
    q = P + d * np.where(escaped, 0.0, hit["t_hit"])[:, None]
    names = np.array(rc.names + ["miss"])[hit["geometry"]]
    outer = 0
    for i in np.flatnonzero(~escaped):
        m = re.match(r"^(room|corridor)([0-9]+)/wall_([snew])$", names[i])
        if not m:
            continue
        owner = bld.plan.rooms if m[1] == "room" else bld.plan.corridors
        r = owner[int(m[2])].rect
        side = m[3]
        out = {"s": r.y0 - q[i, 1], "n": q[i, 1] - r.y1, "w": r.x0 - q[i, 0], "e": q[i, 0] - r.x1}
        seam = any(
            o.grow(0.02).contains(q[i : i + 1, 0], q[i : i + 1, 1])[0]
            and not o.grow(-0.02).contains(q[i : i + 1, 0], q[i : i + 1, 1])[0]
            for o in bld.plan.rects()
        )  # a tie where two walls meet, not a gap
        if abs(out[side] - 0.2) < 3e-3 and not seam:
            outer += not (m[1] == "room" and t_glass[i] < hit["t_hit"][i])
    assert outer == 0


def test_changed_surface_share_is_5_to_15_percent():
    shares = []
    for seed in range(10):
        bld = build_building(seed, changes=apply_changes)
        c = bld.changes
        assert 0.05 <= c["changed_surface_share"] <= 0.15, (seed, c)
        assert c["added"] + c["removed"] + c["moved"] >= 3
        wheres = {p.where for p in bld.parts}
        assert wheres == {"both", "world", "map"}
        # the share is an area ratio of exposed surface, measured on the final geometry
        assert c["changed_area_m2"] == pytest.approx(
            c["changed_surface_share"] * c["total_exposed_area_m2"], rel=0.01
        )
        shares.append(c["changed_surface_share"])
    assert np.ptp(shares) > 0.02


def test_featureless_stretches_hold_nothing():
    seed = _first_seed(lambda s: draw_floor_plan(s).long_corridor is not None)
    bld = build_building(seed, changes=apply_changes)
    c = bld.plan.corridors[bld.plan.long_corridor]
    inner = c.stretch_rect(c.u0 + 0.4, c.u1 - 0.4)
    own = re.compile(rf"^corridor{c.id}/(floor|ceiling|wall_[snew])$")
    for p in bld.parts:
        lo, hi = p.vertices.min(axis=0), p.vertices.max(axis=0)
        overlaps = lo[0] < inner.x1 and hi[0] > inner.x0 and lo[1] < inner.y1 and hi[1] > inner.y0
        if overlaps:
            assert own.match(p.name), p.name
    # and the corridor's own walls are single boxes over the whole stretch (no holes)
    walls = [p for p in bld.parts if re.match(rf"^corridor{c.id}/wall_", p.name)]
    assert len(walls) == 2


# --------------------------------------------------------------------------------------------
# route and motion (no LiDAR)
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def worlds():
    return {s: prepare_procedural(_cfg(seed=s, seconds=70.0)) for s in (0, 1, 2, 7, 8, 14)}


def test_route_keeps_clear_of_every_surface(worlds):
    for seed, w in worlds.items():
        t = np.arange(0.0, w.config.seconds, 0.02)
        _, p = w.trajectory.pose(t)
        d = w.scene.raycaster("world").distance(p, margin=0.35)
        assert d.min() >= 0.3, (seed, d.min(), t[d.argmin()])
        assert w.checks["clearance_ok"]


def test_speeds_and_yaw_rates_are_bounded(worlds):
    fast = 0
    for seed, w in worlds.items():
        c, cfg = w.checks, w.config
        hi = {"handheld": 1.6, "quadruped": 1.0}[cfg.platform]
        assert c["max_speed"] <= 1.1 * hi and c["max_speed"] <= 1.1 * cfg.speed + 0.05, seed
        assert c["max_yaw_rate_deg_s"] <= 250.0, seed
        assert c["max_horizontal_acceleration"] < 4.0, seed
        if cfg.platform == "quadruped":
            assert c["max_yaw_rate_deg_s"] <= 95.0
        else:
            fast += c["max_yaw_rate_deg_s"] > 150.0
        assert c["max_speed"] > 0.5 * cfg.speed  # it does walk
    assert fast >= 2


def test_pauses_are_exactly_still_and_placed_anywhere(worlds):
    kinds = set()
    for _seed, w in worlds.items():
        tr = w.trajectory
        iv = tr.stationary_intervals(min_length=1.0)
        designed = w.metadata()["motion"]["pauses_designed"]
        for a, b in designed:
            if b - a >= 1.1 and b <= w.config.seconds:  # each pause shows up, >= 1 s exactly still
                assert any(x <= a + 0.1 and y >= min(b, w.config.seconds) - 0.1 for x, y in iv)
        for a, b in iv:
            t = np.arange(a, b, 0.01)
            f, om = tr.imu(t, 9.81)
            assert np.abs(om).max() < 1e-12
            assert np.ptp(f, axis=0).max() < 1e-12
            R, p = tr.pose(t)
            assert np.ptp(p, axis=0).max() < 1e-12
            assert np.ptp(R.reshape(-1, 9), axis=0).max() < 1e-12
            _, pm = tr.pose(np.array([(a + b) / 2]))
            for c in w.building.plan.corridors:
                kinds.add("corridor" if c.rect.contains(pm[:, 0], pm[:, 1])[0] else "")
            kinds.add("start" if a == 0.0 else "")
        v0 = np.linalg.norm(tr.velocity(np.array([0.0]))[0])
        kinds.add("in motion at t0" if v0 > 0.2 else "")
    assert {"corridor", "start", "in motion at t0"} <= kinds, kinds


def test_procedural_imu_integrates_back_to_gt():
    w = prepare_procedural(_cfg(seed=1, seconds=30.0, platform="handheld", noiseless=True))
    tr = w.trajectory
    rate = 400
    t = np.arange(0, 30 * rate + 1) / rate
    f, om = tr.imu(t, 9.81)
    i0 = int(np.argmax(np.abs(om[:, 2]) * (t > 2) * (t < 18)))  # around the fastest yaw
    i0 = max(0, i0 - 4 * rate)
    n = 10 * rate + 1
    sl = slice(i0, i0 + n)
    R, p = tr.pose(t[sl])
    q = Rotation.from_matrix(R).as_quat()
    v0 = tr.velocity(t[i0 : i0 + 1])[0]
    _, p_out, q_end = integrate_rk4(t[sl], f[sl], om[sl], q[0], v0, p[0])
    err = np.linalg.norm(p_out - p[::2], axis=1)
    assert np.degrees(np.abs(om[sl, 2]).max()) > 100.0  # a fast turn is in the window
    assert err.max() < 0.02, err.max()
    assert (Rotation.from_quat(q[-1]).inv() * Rotation.from_quat(q_end)).magnitude() < 2e-3


def test_starts_and_platform_visits():
    starts = {prepare_procedural(_cfg(seed=s, seconds=20.0)).metadata()["motion"][
        "starts_in_motion"] for s in range(6)}  # fmt: skip
    assert starts == {True, False}
    seed = _first_seed(lambda s: draw_floor_plan(s).platform_room is not None)
    w = prepare_procedural(_cfg(seed=seed, seconds=180.0))
    meta = w.metadata()
    assert any("platform" in e for e in w.route.events)
    assert meta["platforms"][0]["intervals"]
    _, p = w.trajectory.pose(np.arange(0, 180.0, 0.1))
    rise = meta["platforms"][0]["rise"]
    assert np.ptp(p[:, 2]) > 0.8 * rise  # the body climbs with the floor


# --------------------------------------------------------------------------------------------
# sequences (LiDAR, map)
# --------------------------------------------------------------------------------------------
QUICK = dict(seconds=6.0, lidar="vlp16", rooms=3, tls_step_deg=1.0, map_resolution=0.1)


def test_same_seed_same_files_other_seed_other_world(tmp_path):
    a = simulate_sequence(_cfg(seed=3, **QUICK), tmp_path / "a")
    b = simulate_sequence(_cfg(seed=3, **QUICK), tmp_path / "b")
    c = simulate_sequence(_cfg(seed=4, **QUICK), tmp_path / "c")
    for key in ("bag_ros1", "gt_imu", "gt_scans", "imu_bias", "map_pcd", "map_ply", "metadata"):
        assert a.files[key].read_bytes() == b.files[key].read_bytes(), key
    # other sensors, platform and length: the same world, so the same map
    other = {**QUICK, "lidar": "os1-32", "columns": 512, "seconds": 5.0, "platform": "quadruped"}
    d = simulate_sequence(_cfg(seed=3, write_bags=False, **other), tmp_path / "d")
    assert a.files["map_pcd"].read_bytes() == d.files["map_pcd"].read_bytes()
    assert a.metadata["world"]["rooms"][0]["rect"] == d.metadata["world"]["rooms"][0]["rect"]
    for key in ("bag_ros1", "gt_imu", "map_pcd"):
        assert a.files[key].read_bytes() != c.files[key].read_bytes(), key
    ma, mc = a.metadata, c.metadata
    assert ma["format"] == "paloc-sim/1" and ma["scene"] == "procedural"
    assert ma["world"]["rooms"] != mc["world"]["rooms"]
    for k in ("rooms", "corridors", "pillar_grid_hall", "platforms", "changes", "people",
              "glass", "black_surfaces", "motion", "map", "route"):  # fmt: skip
        assert k in ma["world"], k
    assert ma["world"]["map"]["points"] == ma["map"]["points"] == len(a.map_points)
    assert ma["config"]["world"] == "procedural" and ma["config"]["map_resolution"] == 0.1
    assert ma["stationary_intervals_relative"] == [
        list(x) for x in a.trajectory.stationary_intervals(min_length=1.0)
    ]


def test_people_are_in_the_scans_not_in_the_map(tmp_path):
    res = simulate_sequence(_cfg(seed=2, people=6, seconds=10.0, lidar="vlp16", rooms=3,
                                 tls_step_deg=0.5, map_resolution=0.05), tmp_path)  # fmt: skip
    world = res.metadata["world"]
    assert world["people"]["count"] >= 3
    assert world["lidar_returns"]["people"] > 500
    assert world["lidar_returns"]["scans_with_people"] >= 20
    # no map point where the people walk (their paths keep 0.45 m from every thing)
    tree = cKDTree(res.map_points)
    for wk in world["people"]["walkers"]:
        path = np.asarray(wk["path"])
        s = np.linspace(0, 1, 50)[:, None]
        for a, b in zip(path[:-1], path[1:], strict=True):
            xy = a + s * (b - a)
            for z in (0.5, 1.0, 1.5):
                q = np.column_stack([xy, np.full(len(xy), z)])
                assert np.isinf(tree.query(q, distance_upper_bound=0.15)[0]).all()


def test_glass_lets_most_rays_through():
    seed = _first_seed(lambda s: len(build_building(s).windows) > 0)
    bld = build_building(seed)
    w = bld.windows[0]
    room = bld.plan.rooms[w.room]
    sc = make_scene(bld, None, [])
    rc = WorldRaycaster(sc, "world", 0.1, seed, 7)
    # rays from 0.7 m in front of the window (an area kept free of furniture) at the pane
    u = (w.u0 + w.u1) / 2
    line = room.rect.side_line(w.side)
    z = (w.sill + w.top) / 2
    target = np.array([u, line, z]) if w.side in "sn" else np.array([line, u, z])
    inward = {"s": (0, 1), "n": (0, -1), "w": (1, 0), "e": (-1, 0)}[w.side]
    origin = target + 0.7 * np.array([*inward, 0.0])
    rng = np.random.default_rng(0)
    n = 4000
    aim = target + rng.uniform(-0.2, 0.2, (n, 3))  # fmt: skip
    d = aim - origin
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.broadcast_to(origin, d.shape)
    t_glass = rc.glass.cast(o, d)["t_hit"]
    hit = rc.cast(o, d, key=(1,))
    on_glass = np.isfinite(t_glass) & (t_glass < rc.opaque.cast(o, d)["t_hit"])
    assert on_glass.mean() > 0.9
    returned = hit["geometry"][on_glass] >= rc.n_static
    assert 0.05 < returned.mean() < 0.15  # ~10 % see the pane, the rest what is behind it
    beyond = hit["t_hit"][on_glass][~returned] > t_glass[on_glass][~returned]
    assert beyond.all()
    again = rc.cast(o, d, key=(1,))
    np.testing.assert_array_equal(again["t_hit"], hit["t_hit"])  # seeded by the key


def test_cli_simulate_procedural(tmp_path):
    from typer.testing import CliRunner

    from paloc.cli import app

    out = tmp_path / "cli"
    r = CliRunner().invoke(
        app,
        ["simulate", "--world", "procedural", "--seed", "5", "--seconds", "5", "--lidar",
         "hesai", "--rooms", "3", "--people", "2", "--no-map", "--out", str(out)],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["lidar"]["name"] == "hesai" and meta["seed"] == 5
    assert len(meta["world"]["rooms"]) == 3 and meta["world"]["people"]["count"] <= 2
    drawn = draw_sensors(5)
    assert meta["imu_rate"] == drawn["imu_rate"] and meta["platform"] == drawn["platform"]
    assert (out / "sequence.bag").exists() and not (out / "map.pcd").exists()
    r = CliRunner().invoke(app, ["simulate", "--world", "procedural", "--scene", "mcr",
                                 "--out", str(tmp_path / "x")])  # fmt: skip
    assert r.exit_code != 0


@pytest.mark.slow
def test_full_map_lands_in_2_to_6_million_points(tmp_path):
    res = simulate_sequence(_cfg(seed=0, seconds=6.0, write_bags=False), tmp_path)
    m = res.metadata["world"]["map"]
    assert 2_000_000 <= m["points"] <= 6_000_000, m
    assert m["points"] == len(res.map_points)
    assert res.metadata["map"]["resolution"] == m["resolution"]
    assert res.metadata["map"]["tls_stations"] and len(res.metadata["map"]["tls_stations"]) >= 5


def test_noiseless_returns_lie_on_the_world_or_on_a_person():
    from paloc.sim.lidar import LidarSimulator
    from paloc.sim.lidar_models import get_model
    from paloc.sim.procedural.people import BODY, HEAD
    from paloc.sim.simulate import extrinsic_matrix

    w = prepare_procedural(_cfg(seed=2, people=6, seconds=10.0, lidar="vlp16", rooms=3,
                                noiseless=True))  # fmt: skip
    cfg = w.config
    T = extrinsic_matrix(cfg.extrinsic_xyz, cfg.extrinsic_rpy_deg)
    rc = w.lidar_raycaster()
    sim = LidarSimulator(get_model("vlp16"), rc, w.trajectory, T, range_noise=0.0, dropout=0.0)
    static = w.scene.raycaster("world")
    on_people = 0
    for k in (10, 40, 70, 95):
        sw = sim.sweep(0.1 * k, k)
        geom = sw.geometry.T[sw.valid.T]  # the order of sw.xyz
        R, p = w.trajectory.pose(0.1 * k + sw.t)
        Rl, pl = R @ T[:3, :3], p + np.einsum("nij,j->ni", R, T[:3, 3])
        xyz = np.einsum("nij,nj->ni", Rl, sw.xyz) + pl
        person = geom >= rc.first_person
        d = static.distance(xyz[~person])
        assert d.max() < 1e-3, d.max()
        for i in np.flatnonzero(person):  # on the person's boxes at the point's own time
            wk = rc.people[geom[i] - rc.first_person]
            xy, yaw = wk.state(np.array([0.1 * k + sw.t[i]]))
            c, s = np.cos(-yaw[0]), np.sin(-yaw[0])
            dx, dy = xyz[i, :2] - xy[0]
            local = np.array([c * dx - s * dy, s * dx + c * dy, xyz[i, 2]])
            inside = [
                np.all(np.abs(local - [0, 0, zc]) <= np.array(size) / 2 + 1e-3)
                for size, zc in ((BODY, BODY[2] / 2), (HEAD, BODY[2] + 0.03 + HEAD[2] / 2))
            ]
            assert any(inside)
        on_people += int(person.sum())
    assert on_people > 50
