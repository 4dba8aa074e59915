"""The scene: triangle-mesh parts, a walking path, the TLS stations and a moved object.

The fixed scenes (``scenes``), the procedural worlds, the LiDAR and the prior map all work on
this one type; it says which parts exist when the sequence is recorded and which when the map
was surveyed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from paloc.sim.raycaster import Raycaster
from paloc.sim.walk_path import PathSpec


@dataclass
class Part:
    name: str
    vertices: np.ndarray  # (V, 3) float64
    triangles: np.ndarray  # (T, 3) int
    albedo: float = 0.5
    where: str = "both"  # "both", "world" (only when the sequence is recorded) or "map"


@dataclass
class Scene:
    name: str
    description: str
    parts: list[Part]
    path: PathSpec
    tls_stations: list[tuple[float, float, float]]
    tls_step_deg: float
    moved: dict
    degenerate_point: tuple[float, float, float] | None = None  # corridor: middle of the passage
    extra: dict = field(default_factory=dict)

    def parts_in(self, which: str) -> list[Part]:
        if which not in ("world", "map"):
            raise ValueError(which)
        return [p for p in self.parts if p.where in ("both", which)]

    def mesh_arrays(self, which: str = "world") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All triangles of the world or map as (vertices, triangles, albedo per triangle)."""
        vs, ts, al = [], [], []
        off = 0
        for p in self.parts_in(which):
            vs.append(p.vertices)
            ts.append(p.triangles + off)
            al.append(np.full(len(p.triangles), p.albedo))
            off += len(p.vertices)
        return np.vstack(vs), np.vstack(ts), np.concatenate(al)

    def raycaster(self, which: str = "world") -> Raycaster:
        return Raycaster(self, which)
