"""People walking through the recording (never in the map).

A person is two boxes (body 0.5 x 0.3 x 1.45 m, head 0.2 x 0.22 x 0.27 m, 1.75 m tall) walking
back and forth along a polyline at 1-1.5 m/s; the position is an exact function of time, so
every LiDAR ray sees the person where they are at that ray's own time (``box_hits``). Paths lie
in rooms (between free points, clear of every thing) or along a corridor wall, and a path is
kept only if the person never comes within 0.9 m of the walker of the recorded trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.sim.procedural.building import Building
from paloc.sim.procedural.rooms import Furnished

BODY = (0.3, 0.5, 1.45)  # along the walking direction, across, up
HEAD = (0.22, 0.2, 0.27)
ROBOT_CLEARANCE = 0.9


@dataclass
class Walker:
    path: np.ndarray  # (K, 2) waypoints
    speed: float
    phase: float  # m along the back-and-forth walk at t = 0
    albedo: float
    where: str  # "room3", "corridor1"

    def __post_init__(self) -> None:
        seg = np.linalg.norm(np.diff(self.path, axis=0), axis=1)
        self._s = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self._s[-1])

    def state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Plan position (N, 2) and heading (N,) at times t (relative seconds)."""
        L = self.length
        u = np.mod(self.phase + self.speed * np.asarray(t, dtype=np.float64), 2 * L)
        back = u > L
        s = np.where(back, 2 * L - u, u)
        x = np.interp(s, self._s, self.path[:, 0])
        y = np.interp(s, self._s, self.path[:, 1])
        k = np.clip(np.searchsorted(self._s, s, side="right") - 1, 0, len(self.path) - 2)
        d = self.path[k + 1] - self.path[k]
        h = np.arctan2(d[:, 1], d[:, 0]) + np.where(back, np.pi, 0.0)
        return np.column_stack([x, y]), h

    def summary(self) -> dict:
        return {
            "where": self.where,
            "path": np.round(self.path, 3).tolist(),
            "speed": round(self.speed, 3),
            "length": round(self.length, 3),
        }


def box_hits(
    origins: np.ndarray,
    dirs: np.ndarray,
    centre: np.ndarray,
    yaw: np.ndarray,
    half: tuple[float, float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """Ray / yawed-box intersection per ray (box centre (N, 3) and yaw (N,) per ray): the
    entry distance (inf for a miss or a ray starting inside) and the world normal."""
    c, s = np.cos(yaw), np.sin(yaw)
    o = origins - centre
    ol = np.stack([c * o[:, 0] + s * o[:, 1], -s * o[:, 0] + c * o[:, 1], o[:, 2]], axis=1)
    dl = np.stack(
        [c * dirs[:, 0] + s * dirs[:, 1], -s * dirs[:, 0] + c * dirs[:, 1], dirs[:, 2]], axis=1
    )
    h = np.asarray(half)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dl
        t1 = (-h - ol) * inv
        t2 = (h - ol) * inv
    tmin = np.fmin(t1, t2)
    tmax = np.fmax(t1, t2)
    tn = np.max(tmin, axis=1)
    tf = np.min(tmax, axis=1)
    hit = (tn <= tf) & (tn > 0)
    axis = np.argmax(tmin, axis=1)
    nl = np.zeros_like(ol)
    nl[np.arange(len(ol)), axis] = -np.sign(dl[np.arange(len(ol)), axis])
    nw = np.stack([c * nl[:, 0] - s * nl[:, 1], s * nl[:, 0] + c * nl[:, 1], nl[:, 2]], axis=1)
    return np.where(hit, tn, np.inf), nw


def person_hits(
    walker: Walker, origins: np.ndarray, dirs: np.ndarray, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit of each ray with the person at the ray's time (inf where missed)."""
    best = np.full(len(origins), np.inf)
    normal = np.zeros((len(origins), 3))
    # only rays passing within reach of where the person is during this batch can hit
    xy_q, _ = walker.state(np.linspace(times.min(), times.max(), 5))
    c = xy_q.mean(axis=0)
    r = float(np.linalg.norm(xy_q - c, axis=1).max()) + 0.5
    rx, ry = c[0] - origins[:, 0], c[1] - origins[:, 1]
    dx, dy = dirs[:, 0], dirs[:, 1]
    n2 = dx * dx + dy * dy
    cross = rx * dy - ry * dx
    along = rx * dx + ry * dy
    cand = np.flatnonzero(
        (cross * cross <= r * r * n2) & (along > -r) | (rx * rx + ry * ry < r * r)
    )
    if len(cand) == 0:
        return best, normal
    o, d = origins[cand], dirs[cand]
    xy, yaw = walker.state(times[cand])
    for half, zc in (
        (np.array(BODY) / 2, BODY[2] / 2),
        (np.array(HEAD) / 2, BODY[2] + 0.03 + HEAD[2] / 2),
    ):
        centre = np.column_stack([xy, np.full(len(cand), zc)])
        t, n = box_hits(o, d, centre, yaw, tuple(half))
        better = t < best[cand]
        best[cand[better]] = t[better]
        normal[cand[better]] = n[better]
    return best, normal


def _room_path(fur: Furnished, k: int, rng: np.random.Generator) -> np.ndarray | None:
    """A polyline of up to ``k`` points through free space of the room, every point of it
    0.45 m clear of the furniture and the platform (greedy: random next points, kept when the
    segment to them is clear)."""
    r = fur.room.rect

    def clear(a: np.ndarray, b: np.ndarray) -> bool:
        n = int(np.linalg.norm(b - a) / 0.1) + 2
        x, y = np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n)
        ok = fur.space.clear_of_things(x, y, 0.45)
        if fur.platform is not None:
            ok &= ~fur.platform.footprint(grow=0.45).contains(x, y)
        return bool(ok.all())

    def free_point() -> np.ndarray:
        return np.array([rng.uniform(r.x0 + 0.6, r.x1 - 0.6), rng.uniform(r.y0 + 0.6, r.y1 - 0.6)])

    pts = None
    for _ in range(30):
        p = free_point()
        if clear(p, p):
            pts = [p]
            break
    if pts is None:
        return None
    for _ in range(k - 1):
        for _try in range(30):
            q = free_point()
            if np.linalg.norm(q - pts[-1]) >= 2.0 and clear(pts[-1], q):
                pts.append(q)
                break
    return np.array(pts) if len(pts) >= 2 else None


def draw_people(
    bld: Building,
    n: int,
    robot_xy: np.ndarray,
    robot_t: np.ndarray,
    visited_rooms: list[int],
    visited_corridors: list[int],
    rng: np.random.Generator,
) -> list[Walker]:
    """Up to ``n`` walkers in places the route visits, clear of things and of the robot."""
    out: list[Walker] = []
    rooms = sorted(set(visited_rooms)) or [r.id for r in bld.plan.rooms]
    corrs = sorted({c for c in visited_corridors if bld.plan.corridors[c].length >= 6.0})
    for _ in range(n):
        for _try in range(40):
            speed = float(rng.uniform(1.0, 1.5))
            albedo = float(np.round(rng.uniform(0.15, 0.6), 3))
            if corrs and rng.random() < 0.4:
                c = bld.plan.corridors[corrs[int(rng.integers(len(corrs)))]]
                lat = (c.width / 2 - 0.45) * rng.choice([-1.0, 1.0])
                if c.width / 2 - 0.45 < 0.3:
                    continue
                a = rng.uniform(c.u0 + 0.5, c.u1 - 4.0)
                b = rng.uniform(a + 3.0, c.u1 - 0.5)
                path = np.array([c.point(a, lat), c.point(b, lat)])
                where = f"corridor{c.id}"
            else:
                fur = bld.furnished[rooms[int(rng.integers(len(rooms)))]]
                path = _room_path(fur, int(rng.integers(2, 5)), rng)
                if path is None:
                    continue
                where = f"room{fur.room.id}"
            w = Walker(
                path,
                speed,
                float(rng.uniform(0, 2 * np.linalg.norm(np.diff(path, axis=0), axis=1).sum())),
                albedo,
                where,
            )
            xy, _ = w.state(robot_t)
            if np.min(np.linalg.norm(xy - robot_xy, axis=1)) < ROBOT_CLEARANCE:
                continue
            out.append(w)
            break
    return out
