"""Mesh real points into the surfaces a simulated LiDAR can ray-cast: screened Poisson.

A scan is one-sided samples of surfaces with noise, gaps between scan lines and holes where
nothing was seen; Poisson reconstruction turns it into a continuous surface that follows the
points (normals estimated from the neighbours and turned towards the scanner, which saw the
side they face), fills the gaps between scan lines, and tells by its density where it only
extrapolated: those vertices (the least-supported ``density_quantile``) are trimmed, and what
is left is cropped to the points' bounds. The octree depth follows the extent, so that the
finest cell is about ``TARGET_CELL``. Poisson runs on one thread: its multi-threaded solve is
not bit-reproducible, and the same file must give the same world.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass

import numpy as np

from paloc.sim.prior_map import voxel_downsample

TARGET_CELL = 0.15  # m, finest Poisson cell the automatic depth aims at
DEPTH_RANGE = (6, 11)
NORMAL_RADIUS = 1.0  # m, neighbourhood of a normal (at most NORMAL_NEIGHBORS points)
NORMAL_NEIGHBORS = 30
INPUT_VOXEL_PER_CELL = 0.25  # input thinned to a quarter cell: more adds time, not detail
POISSON_SCALE = 1.1  # open3d's default: the octree is the bounding cube grown by 10 %


@dataclass(frozen=True)
class MeshParams:
    """Everything that shapes the mesh (part of the cache key and of the metadata)."""

    depth: int
    cell: float  # m, the finest octree cell over the points' extent
    density_quantile: float
    scan_origin: tuple[float, float, float]
    scan_radius: float  # m, points kept within it (horizontally) of the origin
    input_voxel: float
    normal_radius: float = NORMAL_RADIUS
    normal_neighbors: int = NORMAL_NEIGHBORS

    def to_dict(self) -> dict:
        return {
            "method": "screened poisson (open3d, one thread)",
            **asdict(self),
            "scan_origin": list(self.scan_origin),
            "normals": "oriented towards scan_origin",
            "crop": "to the points' bounds",
        }


def poisson_depth(extent: float, cell: float = TARGET_CELL) -> int:
    """The octree depth whose finest cell over ``extent`` is at most ``cell`` (clamped)."""
    d = int(np.ceil(np.log2(max(extent * POISSON_SCALE / cell, 1.0))))
    return int(np.clip(d, *DEPTH_RANGE))


def mesh_params(
    points: np.ndarray,
    scan_origin: tuple[float, float, float],
    scan_radius: float,
    density_quantile: float,
    depth: int | None = None,
) -> MeshParams:
    """The resolved parameters for these points (depth from their extent unless given)."""
    extent = float(np.max(points.max(axis=0) - points.min(axis=0)))
    d = poisson_depth(extent) if depth is None else int(depth)
    cell = round(extent * POISSON_SCALE / 2**d, 4)
    voxel = round(cell * INPUT_VOXEL_PER_CELL, 4)
    origin = tuple(float(v) for v in scan_origin)
    return MeshParams(d, cell, float(density_quantile), origin, float(scan_radius), voxel)


@dataclass
class ScanMesh:
    vertices: np.ndarray  # (V, 3) float64
    triangles: np.ndarray  # (T, 3) int32
    info: dict  # params, counts (deterministic: goes into metadata.json)
    build_seconds: float = 0.0  # 0 when it came from the cache
    cached: bool = False


def poisson_mesh(points: np.ndarray, params: MeshParams) -> tuple[np.ndarray, np.ndarray, dict]:
    """(vertices, triangles, counts) of the trimmed, cropped Poisson surface of ``points``."""
    import open3d as o3d

    pts = voxel_downsample(points, params.input_voxel)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pc.estimate_normals(
        o3d.geometry.KDTreeSearchParamHybrid(
            radius=params.normal_radius, max_nn=params.normal_neighbors
        )
    )
    pc.orient_normals_towards_camera_location(np.asarray(params.scan_origin, dtype=np.float64))
    mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
        pc, depth=params.depth, scale=POISSON_SCALE, n_threads=1
    )
    density = np.asarray(density)
    poisson_triangles = len(mesh.triangles)
    if params.density_quantile > 0:
        mesh.remove_vertices_by_mask(density < np.quantile(density, params.density_quantile))
    box = o3d.geometry.AxisAlignedBoundingBox(points.min(axis=0), points.max(axis=0))
    mesh = mesh.crop(box)
    mesh.remove_unreferenced_vertices()
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    triangles = np.asarray(mesh.triangles, dtype=np.int32)
    counts = {
        "input_points": len(pts),
        "poisson_triangles": poisson_triangles,
        "triangles": len(triangles),
        "vertices": len(vertices),
    }
    return vertices, triangles, counts


def build_mesh(points: np.ndarray, params: MeshParams) -> ScanMesh:
    t0 = time.perf_counter()
    vertices, triangles, counts = poisson_mesh(points, params)
    if len(triangles) == 0:
        from paloc.errors import ConfigError

        raise ConfigError("scan_map", "the Poisson mesh of the points is empty")
    info = json.loads(json.dumps({**params.to_dict(), **counts}))  # as the cache gives it back
    return ScanMesh(vertices, triangles, info, time.perf_counter() - t0)
