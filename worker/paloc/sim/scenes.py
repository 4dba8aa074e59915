"""Triangle-mesh scenes modelled on the PALoc paper's sequences, with walking paths.

A ``Scene`` is a list of parts (triangle meshes with an albedo), a closed walking path, the
stations of the terrestrial laser scan that makes the prior map, and one object that is at a
different place in the world (when the sequence is recorded) than in the map (when the TLS
survey was made). All coordinates are metres in the world frame, z up, floor at z = 0. The
type is in ``scene_types``, the shapes in ``mesh_builder``, the ray casting in ``raycaster``.

- ``mcr``: a motion-capture-room-like hall (14 x 11 x 4 m) with a camera truss, pillars,
  tables, shelves and boxes; loop around the room centre. Moved object: a cabinet.
- ``corridor``: a straight 40 m long, 2.4 m wide, 2.8 m high passage between two courtyards. Its
  inside is perfectly featureless (planar floor, walls and ceiling, no openings), and the
  courtyards keep every object out of the wedge of rays that leaves the passage from its middle,
  so a LiDAR in the middle of the passage sees only surfaces whose normals are perpendicular to
  the passage axis: ICP against any map is exactly degenerate along x there. The loop walks
  through the passage, makes a U-turn in the far courtyard and comes back. Moved object: a
  vending machine.
- ``multilevel``: a split-level atrium; a 12 m ramp (and stairs beside it) climbs 1.5 m from the
  lower floor to the upper floor, like FusionPortable's escalator sequences. The loop goes up the
  ramp, turns on the upper floor and comes down. Moved object: a display stand.
- ``campus``: ground, buildings 8-40 m high around a quad, trees, lamp posts, benches, hedges,
  parked cars, far buildings beyond 100 m. Moved object: a parked car.
"""

from __future__ import annotations

import numpy as np

from paloc.sim.mesh_builder import Builder, yaw_pitch_rotation
from paloc.sim.scene_types import Scene
from paloc.sim.walk_path import PathSpec

SCENES = ("mcr", "corridor", "multilevel", "campus")


def _moved_box(b: Builder, name: str, size, world_xyyaw, map_xyyaw, albedo=0.6) -> dict:
    """The same box at one place in the world and another in the map."""
    sx, sy, sz = size
    for where, (x, y, yaw) in (("world", world_xyyaw), ("map", map_xyyaw)):
        b.box(f"moved:{name}", (x, y, sz / 2), size, yaw, albedo=albedo, where=where)

    def bbox(x, y, yaw):
        R = yaw_pitch_rotation(yaw)[:2, :2]
        c = np.array([[sx, sy], [sx, -sy], [-sx, sy], [-sx, -sy]]) / 2 @ R.T + [x, y]
        return [
            [float(c[:, 0].min()), float(c[:, 1].min()), 0.0],
            [float(c[:, 0].max()), float(c[:, 1].max()), float(sz)],
        ]

    return {
        "name": name,
        "size": [float(s) for s in size],
        "world": {"xy_yaw": [float(v) for v in world_xyyaw], "bbox": bbox(*world_xyyaw)},
        "map": {"xy_yaw": [float(v) for v in map_xyyaw], "bbox": bbox(*map_xyyaw)},
    }


# --------------------------------------------------------------------------------------------
# scenes
# --------------------------------------------------------------------------------------------
def _mcr() -> Scene:
    b = Builder()
    b.room("hall", (-7, -5.5, 0), (7, 5.5, 4.0))
    # camera truss at 3.3 m with cameras
    for y in (-5.1, 5.1):
        b.aabb("truss", (-6.7, y - 0.05, 3.25), (6.7, y + 0.05, 3.35), 0.8)
    for x in (-6.6, 6.6):
        b.aabb("truss", (x - 0.05, -5.1, 3.25), (x + 0.05, 5.1, 3.35), 0.8)
    for x in np.linspace(-6, 6, 6):
        for y in (-5.0, 5.0):
            b.box("camera", (x, y * 0.99, 3.15), (0.14, 0.14, 0.12), albedo=0.2)
    for y in np.linspace(-4, 4, 4):
        for x in (-6.5, 6.5):
            b.box("camera", (x, y, 3.15), (0.14, 0.14, 0.12), albedo=0.2)
    # pillars and wall furniture
    for x, y in ((-2.0, 1.0), (2.2, -0.8)):
        b.box("pillar", (x, y, 2.0), (0.45, 0.45, 4.0), albedo=0.7)
    b.aabb("whiteboard", (-3.0, 5.38, 0.9), (0.5, 5.5, 2.1), 0.9)
    b.aabb("screen", (-7.0, -2.0, 1.2), (-6.9, 0.5, 2.6), 0.1)
    b.aabb("door_frame", (3.0, -5.5, 0), (3.15, -5.35, 2.2), 0.4)
    b.aabb("door_frame", (4.1, -5.5, 0), (4.25, -5.35, 2.2), 0.4)
    b.aabb("door_frame", (3.0, -5.5, 2.05), (4.25, -5.35, 2.2), 0.4)
    for i, x in enumerate(np.linspace(-5.5, 1.5, 5)):
        b.aabb(f"shelf{i}", (x - 0.5, 4.75, 0), (x + 0.5, 5.35, 2.0 - 0.25 * (i % 2)), 0.55)
    b.aabb("radiator", (-6.95, 2.0, 0.2), (-6.85, 4.0, 0.8), 0.8)
    b.aabb("cabinet", (6.3, -4.8, 0), (6.9, -3.2, 1.1), 0.5)
    b.aabb("cabinet", (6.3, 3.0, 0), (6.9, 4.6, 1.6), 0.5)
    b.aabb("crate", (-6.6, -5.1, 0), (-5.8, -4.3, 0.8), 0.45)
    b.aabb("crate", (-6.7, -4.2, 0), (-6.0, -3.4, 0.5), 0.45)
    # inside the loop
    b.table("table_a", (0.0, 1.2), yaw=0.2)
    b.table("table_b", (-0.5, -1.2), size=(1.2, 0.7), yaw=-0.3)
    b.box("robot_base", (1.0, 0.3, 0.35), (0.6, 0.6, 0.7), yaw=0.5, albedo=0.3)
    b.cylinder("robot_arm", (1.0, 0.3, 0.7), 0.08, 0.9, albedo=0.8)
    b.box("box", (-1.2, 0.0, 0.2), (0.4, 0.4, 0.4), yaw=0.7, albedo=0.6)
    b.box("tripod", (2.8, 1.0, 0.8), (0.1, 0.1, 1.6), albedo=0.2)
    # around the loop
    b.box("chair", (-5.6, 1.0, 0.45), (0.5, 0.5, 0.9), yaw=0.3, albedo=0.3)
    b.box("chair", (5.5, 0.0, 0.45), (0.5, 0.5, 0.9), yaw=-0.4, albedo=0.3)
    b.table("side_table", (-1.0, -4.6), size=(1.8, 0.7), yaw=0.0)
    moved = _moved_box(b, "cabinet", (0.6, 1.2, 1.9), (6.3, -1.2, 0.0), (6.3, 1.6, 0.0), 0.55)
    path = PathSpec(
        waypoints=np.array([[-4.5, -3.0], [4.5, -3.0], [4.5, 3.0], [-4.5, 3.0]]),
        anchor=(0.0, -3.0),
        corner_radius=1.6,
    )
    return Scene(
        name="mcr",
        description="motion-capture-room-like hall 14 x 11 x 4 m with truss, pillars, "
        "tables and shelves; loop of 9 x 6 m around the centre",
        parts=b.parts,
        path=path,
        tls_stations=[(-3.5, -1.8, 1.5), (3.5, 2.0, 1.5), (-5.0, 3.6, 1.5)],
        tls_step_deg=0.2,
        moved=moved,
    )


def _corridor() -> Scene:
    b = Builder()
    L, W, H = 40.0, 2.4, 2.8
    hw = W / 2
    b.quad("ground", (-170, -150, 0), (210, -150, 0), (210, 150, 0), (-170, 150, 0), 0.3)
    b.quad("passage/wall_l", (0, hw, 0), (L, hw, 0), (L, hw, H), (0, hw, H), 0.7)
    b.quad("passage/wall_r", (0, -hw, 0), (0, -hw, H), (L, -hw, H), (L, -hw, 0), 0.7)
    b.quad("passage/ceiling", (0, -hw, H), (0, hw, H), (L, hw, H), (L, -hw, H), 0.8)
    # Objects outside the passage stay out of the wedge |y| < hw + 0.1 * D (D: distance from
    # the nearest mouth) that rays leaving the passage from its middle can reach.
    # courtyard A (x < 0)
    b.aabb("building_a1", (-30, 4.5, 0), (-6, 16, 9), 0.6)
    b.aabb("building_a2", (-24, -17, 0), (-4, -5, 12), 0.55)
    b.aabb("annex", (-5.5, -10, 0), (-1.0, -5.0, 3.5), 0.6)
    b.aabb("annex", (-5.5, 5.0, 0), (-1.0, 9.0, 3.0), 0.6)
    b.aabb("far_building", (-85, 18, 0), (-60, 40, 14), 0.5)
    b.aabb("far_building", (-75, -45, 0), (-55, -20, 10), 0.5)
    for i, (x, y) in enumerate(((-8.0, 4.6), (-15.0, 4.8), (-11.5, -5.2), (-19, -4.9))):
        b.tree(f"tree_a{i}", x, y, crown_r=1.2)
    for x in (-1.5, -3.0):
        for y in (-2.2, 2.2):
            b.cylinder("bollard", (x, y, 0), 0.1, 0.9, n=8, albedo=0.8)
    b.box("bench", (-4.0, 2.7, 0.22), (1.6, 0.5, 0.45), albedo=0.4)
    b.box("bench", (-7.0, -3.0, 0.22), (1.6, 0.5, 0.45), albedo=0.4)
    b.lamp("lamp_a", -10.0, 3.6)
    b.lamp("lamp_a", -10.0, -3.6)
    b.aabb("kiosk", (-15.0, -5.0, 0), (-13.0, -3.2, 2.5), 0.5)
    # courtyard B (x > L): the U-turn
    b.aabb("building_b1", (L + 6, 5.0, 0), (L + 30, 15, 10), 0.6)
    b.aabb("building_b2", (L + 4, -16, 0), (L + 22, -6.0, 14), 0.55)
    b.aabb("far_building", (L + 60, 25, 0), (L + 85, 45, 20), 0.5)
    for i, (x, y) in enumerate(((L + 8, 4.6), (L + 16, -4.8), (L + 12, 5.2))):
        b.tree(f"tree_b{i}", x, y, crown_r=1.2)
    b.lamp("lamp_b", L + 4.0, 3.0)
    b.lamp("lamp_b", L + 4.0, -3.0)
    b.box("planter", (L + 2.5, 2.6, 0.3), (1.0, 0.6, 0.6), albedo=0.4)
    b.box("planter", (L + 2.5, -2.6, 0.3), (1.0, 0.6, 0.6), albedo=0.4)
    b.box("bike_rack", (L + 9.0, -3.8, 0.4), (3.0, 0.4, 0.8), albedo=0.7)
    moved = _moved_box(
        b, "vending_machine", (0.9, 0.8, 1.9), (-6.0, -3.1, 0.0), (-9.5, -3.2, 0.0), 0.7
    )
    path = PathSpec(
        waypoints=np.array(
            [
                [-9, 0.35],
                [L + 3, 0.35],
                [L + 7, 2.5],
                [L + 9, 0],
                [L + 7, -2.5],
                [L + 3, -0.35],
                [-9, -0.35],
                [-13, -2.5],
                [-15, 0],
                [-13, 2.5],
            ]
        ),
        anchor=(L / 2, 0.35),
        corner_radius=1.5,
    )
    return Scene(
        name="corridor",
        description="40 m straight featureless passage (2.4 x 2.8 m) between two courtyards; "
        "exactly degenerate along its axis in the middle; U-turn in the far courtyard",
        parts=b.parts,
        path=path,
        tls_stations=[
            (6.0, 0.0, 1.5),
            (20.0, 0.0, 1.5),
            (34.0, 0.0, 1.5),
            (-8.0, 2.0, 1.5),
            (L + 7.0, -2.0, 1.5),
        ],
        tls_step_deg=0.15,
        moved=moved,
        degenerate_point=(L / 2, 0.35, 1.35),
        extra={"passage": {"x": [0.0, L], "width": W, "height": H}},
    )


def _ramp_and_stairs(b: Builder, x0: float, x1: float, rise: float, yr: float) -> None:
    """The atrium's ramp (x0..x1, half width ``yr``) with handrails, the stairs beside it and
    the balustrade along the upper floor's edge, which leaves both open."""
    b.prism_xz("ramp", [(x0, 0.0), (x1, 0.0), (x1, rise)], -yr, yr, 0.45)
    slope = np.arctan2(rise, x1 - x0)
    for y in (-yr - 0.05, yr + 0.05):
        b.box(
            "handrail",
            ((x0 + x1) / 2, y, rise / 2 + 1.0),
            (np.hypot(x1 - x0, rise), 0.06, 0.06),
            pitch=-slope,
            albedo=0.8,
        )
        for xp in np.linspace(x0 + 0.5, x1 - 0.5, 6):
            zt = rise * (xp - x0) / (x1 - x0)
            b.box("rail_post", (xp, y, (zt + 1.0) / 2), (0.05, 0.05, zt + 1.0), albedo=0.8)
    n_steps = 10
    run = 6.0 / n_steps
    for i in range(n_steps):
        b.aabb(
            "step", (6.0 + i * run, 3.0, 0.0), (6.0 + (i + 1) * run, 5.0, (i + 1) * rise / 10), 0.5
        )
    for ya, yb in ((-8.0, -yr - 0.1), (yr + 0.1, 3.0), (5.0, 8.0)):
        b.aabb("balustrade", (x1 + 0.05, ya, rise), (x1 + 0.12, yb, rise + 1.0), 0.9)


def _multilevel() -> Scene:
    b = Builder()
    rise, x0, x1 = 1.5, 0.0, 12.0
    yr = 1.6  # ramp half width
    b.aabb("lower_floor", (-14.2, -8.2, -0.2), (x1, 8.2, 0.0), 0.35)
    b.aabb("upper_floor", (x1, -8.2, -0.2), (26.2, 8.2, rise), 0.4)
    b.aabb("ceiling", (-14.2, -8.2, 6.0), (26.2, 8.2, 6.2), 0.8)
    b.aabb("wall_n", (-14.2, 8.0, 0), (26.2, 8.2, 6), 0.7)
    b.aabb("wall_s", (-14.2, -8.2, 0), (26.2, -8.0, 6), 0.7)
    b.aabb("wall_w", (-14.2, -8.0, 0), (-14.0, 8.0, 6), 0.7)
    b.aabb("wall_e", (26.0, -8.0, 0), (26.2, 8.0, 6), 0.7)
    _ramp_and_stairs(b, x0, x1, rise, yr)
    for x, y in ((-6, 5), (-6, -5), (4, -5.5), (18, 5), (18, -5), (24, 0.0)):
        zb = rise if x > x1 else 0.0
        b.box("pillar", (x, y, (6.0 + zb) / 2), (0.6, 0.6, 6.0 - zb), albedo=0.7)
    b.aabb("kiosk", (-12.5, -7.5, 0), (-10.0, -5.5, 2.6), 0.5)
    b.aabb("shop_front", (-13.0, 7.6, 0), (-4.0, 8.0, 3.0), 0.3)
    b.aabb("shop_front", (14.0, 7.6, rise), (24.0, 8.0, rise + 3.0), 0.3)
    b.box("bench", (-3.0, -6.5, 0.22), (2.0, 0.5, 0.45), albedo=0.4)
    b.box("bench", (20.0, -6.8, rise + 0.22), (2.0, 0.5, 0.45), albedo=0.4)
    b.cylinder("planter", (-9.0, 6.0, 0.0), 0.6, 0.8, albedo=0.4)
    b.blob("bush", (-9.0, 6.0, 1.3), (0.8, 0.8, 0.6), albedo=0.3)
    b.aabb("escalator_housing", (2.0, -7.8, 0.0), (10.0, -6.2, 1.2), 0.6)
    moved = _moved_box(
        b, "display_stand", (1.2, 0.6, 1.8), (23.0, 4.6, 0.4), (23.5, -4.2, -0.2), 0.75
    )
    for p in b.parts:  # the stand stands on the upper floor
        if p.name == "moved:display_stand":
            p.vertices[:, 2] += rise
    for key in ("world", "map"):
        moved[key]["bbox"][0][2] += rise
        moved[key]["bbox"][1][2] += rise

    def ground(x, y):
        return rise * np.clip((np.asarray(x) - x0) / (x1 - x0), 0.0, 1.0)

    path = PathSpec(
        waypoints=np.array(
            [
                [-2, 0.6],
                [x1 + 2, 0.6],
                [20, 3.0],
                [22, 0.0],
                [20, -3.0],
                [x1 + 2, -0.6],
                [-2, -0.6],
                [-8, -3.0],
                [-10, 0.0],
                [-8, 3.0],
            ]
        ),
        anchor=((x0 + x1) / 2, 0.6),
        ground=ground,
        corner_radius=2.0,
    )
    return Scene(
        name="multilevel",
        description="split-level atrium; a 12 m ramp (and stairs) climbs 1.5 m to the upper "
        "floor; the loop goes up the ramp and back down",
        parts=b.parts,
        path=path,
        tls_stations=[
            (-8.0, 0.0, 1.5),
            (-2.0, 5.5, 1.5),
            (18.0, 0.0, rise + 1.5),
            (6.0, -3.5, 1.5),
        ],
        tls_step_deg=0.2,
        moved=moved,
        extra={"ramp": {"x": [x0, x1], "rise": rise, "half_width": yr}},
    )


def _campus() -> Scene:
    b = Builder()
    b.quad("ground", (-220, -220, 0), (220, -220, 0), (220, 220, 0), (-220, 220, 0), 0.3)
    b.aabb("building_north", (-50, 32, 0), (30, 50, 18), 0.6)
    b.aabb("building_north_wing", (30, 38, 0), (42, 62, 12), 0.55)
    b.aabb("building_east", (48, -30, 0), (70, 25, 24), 0.5)
    b.aabb("building_south", (-40, -60, 0), (40, -35, 12), 0.6)
    b.aabb("building_south_wing", (-40, -35, 0), (-25, -28, 8), 0.6)
    b.aabb("building_west", (-80, -20, 0), (-55, 35, 15), 0.55)
    b.aabb("tower", (95, 70, 0), (115, 90, 40), 0.5)
    b.aabb("far_block", (-140, -90, 0), (-110, -50, 20), 0.5)
    b.aabb("far_block", (120, -110, 0), (160, -80, 16), 0.5)
    b.aabb("canopy", (-10, 22, 3.0), (10, 26, 3.3), 0.7)
    for x in (-9.5, 9.5):
        b.cylinder("canopy_post", (x, 24, 0), 0.15, 3.0, albedo=0.7)
    # hedges around the lawn (the loop runs outside them)
    b.aabb("hedge", (-26, -11.5, 0), (26, -10.5, 0.8), 0.3)
    b.aabb("hedge", (-26, 10.5, 0), (26, 11.5, 0.8), 0.3)
    b.aabb("hedge", (-26, -10.5, 0), (-25, 10.5, 0.8), 0.3)
    b.aabb("hedge", (25, -10.5, 0), (26, -4, 0.8), 0.3)
    b.aabb("hedge", (25, 4, 0), (26, 10.5, 0.8), 0.3)
    b.box("sculpture", (0, 0, 1.5), (1.2, 1.2, 3.0), yaw=0.6, albedo=0.8)
    rng = np.random.default_rng(7)  # fixed scene layout
    k = 0
    for x in np.arange(-28, 29, 8):
        for y in (-19.0, 19.0):
            b.tree(
                f"tree{k}",
                x + rng.uniform(-1, 1),
                y + rng.uniform(-0.5, 0.5),
                trunk_h=rng.uniform(2.3, 3.2),
                crown_r=rng.uniform(1.4, 2.2),
            )
            k += 1
    for y in np.arange(-8, 9, 8):
        for x in (-35.0, 35.0):
            b.tree(f"tree{k}", x, y + rng.uniform(-1, 1), crown_r=rng.uniform(1.4, 2.0))
            k += 1
    for x in (-20, 0, 20):
        for y in (-13.0, 13.0):
            b.lamp("lamp", x, y)
    for x in (-12, 12):
        b.box("bench", (x, -12.6, 0.22), (1.8, 0.5, 0.45), albedo=0.4)
        b.box("bench", (x, 12.6, 0.22), (1.8, 0.5, 0.45), albedo=0.4)
    b.box("bin", (33.5, -13, 0.45), (0.5, 0.5, 0.9), albedo=0.6)
    b.box("bike_rack", (-20, -17.5, 0.4), (4.0, 0.5, 0.8), albedo=0.7)
    for i, x in enumerate(np.arange(-30, 31, 6.0)):
        if i == 5:
            continue  # the moved car's world spot
        b.box(
            f"car{i}",
            (x, -26.0, 0.75),
            (4.5, 1.9, 1.5),
            yaw=np.pi / 2 * 0.02 * (i % 3),
            albedo=0.4 + 0.05 * (i % 4),
        )
    moved = _moved_box(b, "car", (4.5, 1.9, 1.5), (0.0, -26.0, 0.0), (9.0, -30.5, 0.3), 0.5)
    path = PathSpec(
        waypoints=np.array([[-30, -15], [30, -15], [30, 15], [-30, 15]]),
        anchor=(0.0, -15.0),
        corner_radius=4.0,
    )
    return Scene(
        name="campus",
        description="outdoor quad with buildings 8-40 m high (some > 100 m away), trees, "
        "lamps, hedges and parked cars; 60 x 30 m loop around the lawn",
        parts=b.parts,
        path=path,
        tls_stations=[
            (-30, -18, 1.6),
            (30, -18, 1.6),
            (30, 18, 1.6),
            (-30, 18, 1.6),
            (0, 16, 1.6),
        ],
        tls_step_deg=0.15,
        moved=moved,
    )


_BUILDERS = {"mcr": _mcr, "corridor": _corridor, "multilevel": _multilevel, "campus": _campus}


def build_scene(name: str) -> Scene:
    if name not in _BUILDERS:
        raise KeyError(f"unknown scene {name!r}; known: {list(SCENES)}")
    return _BUILDERS[name]()
