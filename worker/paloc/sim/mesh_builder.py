"""Mesh primitives a scene is made of: boxes, quads, cylinders, blobs, prisms, rooms, trees.

Every fixed scene and every procedural world is assembled from these few shapes; ``Builder``
collects them as the scene's parts.
"""

from __future__ import annotations

import numpy as np

from paloc.sim.scene_types import Part

_BOX_TRI = np.array(
    [
        [0, 2, 1], [0, 3, 2],  # bottom (z-)
        [4, 5, 6], [4, 6, 7],  # top (z+)
        [0, 1, 5], [0, 5, 4],  # y-
        [1, 2, 6], [1, 6, 5],  # x+
        [2, 3, 7], [2, 7, 6],  # y+
        [3, 0, 4], [3, 4, 7],  # x-
    ]
)  # fmt: skip


def yaw_pitch_rotation(yaw: float = 0.0, pitch: float = 0.0) -> np.ndarray:
    """Rotation by ``pitch`` about y, then ``yaw`` about z."""
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return Rz @ Ry


class Builder:
    """Collects the parts of a scene, made of boxes, quads, cylinders, blobs and prisms."""

    def __init__(self) -> None:
        self.parts: list[Part] = []

    def add(self, name, vertices, triangles, albedo=0.5, where="both") -> Part:
        part = Part(name, np.asarray(vertices, float), np.asarray(triangles, int), albedo, where)
        self.parts.append(part)
        return part

    def box(self, name, center, size, yaw=0.0, pitch=0.0, albedo=0.5, where="both") -> Part:
        sx, sy, sz = (s / 2 for s in size)
        corners = np.array(
            [[-sx, -sy, -sz], [sx, -sy, -sz], [sx, sy, -sz], [-sx, sy, -sz],
             [-sx, -sy, sz], [sx, -sy, sz], [sx, sy, sz], [-sx, sy, sz]]
        )  # fmt: skip
        v = corners @ yaw_pitch_rotation(yaw, pitch).T + np.asarray(center, float)
        return self.add(name, v, _BOX_TRI, albedo, where)

    def aabb(self, name, lo, hi, albedo=0.5, where="both") -> Part:
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        return self.box(name, (lo + hi) / 2, hi - lo, albedo=albedo, where=where)

    def quad(self, name, p0, p1, p2, p3, albedo=0.5, where="both") -> Part:
        return self.add(name, [p0, p1, p2, p3], [[0, 1, 2], [0, 2, 3]], albedo, where)

    def cylinder(self, name, base, radius, height, n=12, albedo=0.5, where="both") -> Part:
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        ring = np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)
        b = np.asarray(base, float)
        v = np.vstack(
            [
                np.column_stack([ring + b[:2], np.full(n, b[2])]),
                np.column_stack([ring + b[:2], np.full(n, b[2] + height)]),
                [b, b + [0, 0, height]],
            ]
        )
        tri = []
        for i in range(n):
            j = (i + 1) % n
            tri += [[i, j, n + j], [i, n + j, n + i], [2 * n, j, i], [2 * n + 1, n + i, n + j]]
        return self.add(name, v, tri, albedo, where)

    def blob(self, name, center, radius, albedo=0.4, where="both") -> Part:
        """An icosphere (subdivided once): tree crowns, bushes."""
        t = (1 + 5**0.5) / 2
        v = np.array(
            [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
             [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float
        )  # fmt: skip
        f = np.array(
            [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
             [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
             [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
        )  # fmt: skip
        verts = list(v / np.linalg.norm(v, axis=1, keepdims=True))
        mid: dict[tuple[int, int], int] = {}

        def m(a: int, b: int) -> int:
            key = (min(a, b), max(a, b))
            if key not in mid:
                p = verts[a] + verts[b]
                verts.append(p / np.linalg.norm(p))
                mid[key] = len(verts) - 1
            return mid[key]

        faces = []
        for a, b, c in f:
            ab, bc, ca = m(a, b), m(b, c), m(c, a)
            faces += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        vv = np.asarray(verts) * np.asarray(radius, float) + np.asarray(center, float)
        return self.add(name, vv, faces, albedo, where)

    def prism_xz(self, name, profile_xz, y0, y1, albedo=0.5, where="both") -> Part:
        """A convex polygon in the x-z plane extruded from y0 to y1 (ramps)."""
        p = np.asarray(profile_xz, float)
        n = len(p)
        v = np.vstack(
            [
                np.column_stack([p[:, 0], np.full(n, y0), p[:, 1]]),
                np.column_stack([p[:, 0], np.full(n, y1), p[:, 1]]),
            ]
        )
        tri = []
        for i in range(1, n - 1):
            tri += [[0, i, i + 1], [n, n + i + 1, n + i]]
        for i in range(n):
            j = (i + 1) % n
            tri += [[i, j, n + j], [i, n + j, n + i]]
        return self.add(name, v, tri, albedo, where)

    def table(self, name, center_xy, size=(1.6, 0.8), height=0.75, yaw=0.0, albedo=0.6):
        cx, cy = center_xy
        self.box(
            f"{name}/top", (cx, cy, height - 0.02), (size[0], size[1], 0.04), yaw, albedo=albedo
        )
        R = yaw_pitch_rotation(yaw)
        for sx in (-1, 1):
            for sy in (-1, 1):
                off = R @ np.array([sx * (size[0] / 2 - 0.05), sy * (size[1] / 2 - 0.05), 0])
                self.box(
                    f"{name}/leg",
                    (cx + off[0], cy + off[1], (height - 0.04) / 2),
                    (0.05, 0.05, height - 0.04),
                    yaw,
                    albedo=0.3,
                )

    def tree(self, name, x, y, trunk_h=2.6, crown_r=1.8):
        self.cylinder(f"{name}/trunk", (x, y, 0), 0.18, trunk_h + 0.5, n=8, albedo=0.25)
        self.blob(
            f"{name}/crown",
            (x, y, trunk_h + crown_r * 0.8),
            (crown_r, crown_r, crown_r * 0.9),
            albedo=0.35,
        )

    def lamp(self, name, x, y, h=5.0):
        self.cylinder(f"{name}/pole", (x, y, 0), 0.07, h, n=8, albedo=0.5)
        self.box(f"{name}/head", (x, y, h + 0.1), (0.5, 0.25, 0.2), albedo=0.7)

    def room(self, name, lo, hi, wall=0.2, albedo=0.7, floor_albedo=0.35, ceiling=True):
        (x0, y0, z0), (x1, y1, z1) = lo, hi
        w = wall
        self.aabb(f"{name}/floor", (x0 - w, y0 - w, z0 - w), (x1 + w, y1 + w, z0), floor_albedo)
        if ceiling:
            self.aabb(f"{name}/ceiling", (x0 - w, y0 - w, z1), (x1 + w, y1 + w, z1 + w), 0.8)
        self.aabb(f"{name}/wall_n", (x0 - w, y1, z0), (x1 + w, y1 + w, z1), albedo)
        self.aabb(f"{name}/wall_s", (x0 - w, y0 - w, z0), (x1 + w, y0, z1), albedo)
        self.aabb(f"{name}/wall_e", (x1, y0, z0), (x1 + w, y1, z1), albedo)
        self.aabb(f"{name}/wall_w", (x0 - w, y0, z0), (x0, y1, z1), albedo)
