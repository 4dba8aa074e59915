"""Rays and distances against a scene's triangle meshes, with per-part albedo.

The LiDAR casts rays at the world's parts and the prior map samples the map's; both need the
hit distance, normal and albedo, and the map's noise model needs exact point-to-surface
distances, which open3d's closest-point query gets wrong by millimetres on long thin
triangles. This module wraps open3d's ``RaycastingScene`` with both.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from paloc.sim.scene_types import Part, Scene


class Raycaster:
    """An open3d RaycastingScene over the world or map parts, with per-part albedo.

    ``parts`` restricts it to a subset of those parts (e.g. everything but the glass).
    """

    def __init__(self, scene: Scene, which: str, parts: list[Part] | None = None):
        import open3d as o3d

        self._o3d = o3d
        self.scene = o3d.t.geometry.RaycastingScene()
        albedo = []
        names = []
        self._tris: list[np.ndarray] = []  # (T, 3, 3) float64 per geometry, for exact distances
        for p in scene.parts_in(which) if parts is None else parts:
            self._tris.append(p.vertices[p.triangles])
            gid = self.scene.add_triangles(
                o3d.core.Tensor(np.ascontiguousarray(p.vertices, dtype=np.float32)),
                o3d.core.Tensor(np.ascontiguousarray(p.triangles, dtype=np.uint32)),
            )
            assert gid == len(albedo)
            albedo.append(p.albedo)
            names.append(p.name)
        self._boxes = [
            (t.reshape(-1, 3).min(axis=0), t.reshape(-1, 3).max(axis=0)) for t in self._tris
        ]
        self.albedo = np.asarray(albedo + [0.0], dtype=np.float64)  # last: invalid id
        self.names = names

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> dict[str, np.ndarray]:
        """Cast rays (unit directions); returns t_hit (inf for a miss), normal, albedo, geom."""
        rays = np.empty((len(origins), 6), dtype=np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        out = self.scene.cast_rays(self._o3d.core.Tensor(rays))
        t = out["t_hit"].numpy().astype(np.float64)
        gid = out["geometry_ids"].numpy().astype(np.int64)
        gid = np.where(gid >= len(self.names), len(self.names), gid)
        return {
            "t_hit": t,
            "normal": out["primitive_normals"].numpy().astype(np.float64),
            "albedo": self.albedo[gid],
            "geometry": gid,
        }

    def distance(self, points: np.ndarray, margin: float = 0.01, exact: bool = True) -> np.ndarray:
        """Unsigned distance of each point to the surfaces, exact (float64) below ``margin``.

        open3d's closest-point query is only approximate on long thin triangles (mm errors
        for a 13 m x 0.1 m face), so every part whose bounding box (grown by ``margin``) holds
        a point is measured exactly against all its triangles; beyond ``margin`` the
        approximate distance is returned.
        """
        pts = np.asarray(points, dtype=np.float64)
        q = self._o3d.core.Tensor(np.ascontiguousarray(pts, dtype=np.float32))
        approx = self.scene.compute_distance(q).numpy().astype(np.float64)
        if not exact:
            return approx
        best = np.full(len(pts), np.inf)
        near = np.flatnonzero(approx < 10 * margin + 0.01)  # the rest is far from everything
        sub = pts[near]
        for tris, (lo, hi) in zip(self._tris, self._boxes, strict=True):
            inside = np.all((sub >= lo - margin) & (sub <= hi + margin), axis=1)
            idx = near[inside]
            for chunk in np.array_split(idx, max(1, len(idx) * len(tris) // 2_000_000 + 1)):
                if len(chunk) == 0:
                    continue
                pp = np.repeat(pts[chunk], len(tris), axis=0)
                tt = np.tile(tris, (len(chunk), 1, 1))
                d = point_triangle_distance(pp, tt).reshape(len(chunk), len(tris)).min(axis=1)
                best[chunk] = np.minimum(best[chunk], d)
        return np.where(best < margin, best, np.minimum(best, approx))


def point_triangle_distance(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Exact distance from points (N, 3) to triangles (N, 3, 3) (Ericson, RTCD 5.1.5)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v_in = vb / denom
        w_in = vc / denom
        closest = a + ab * v_in[:, None] + ac * w_in[:, None]  # inside the face
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    cases = [
        ((d1 <= 0) & (d2 <= 0), a),
        ((d3 >= 0) & (d4 <= d3), b),
        ((d6 >= 0) & (d5 <= d6), c),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * t_ab[:, None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * t_ac[:, None]),
        ((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + (c - b) * t_bc[:, None]),
    ]
    done = np.zeros(len(p), dtype=bool)
    for cond, q in cases:
        m = cond & ~done
        closest[m] = q[m]
        done |= m
    return np.linalg.norm(p - closest, axis=1)
