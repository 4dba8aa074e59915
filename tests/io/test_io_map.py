"""Prior-map loading from files written by open3d, laspy and pye57 themselves."""

from __future__ import annotations

import laspy
import numpy as np
import open3d as o3d
import pye57
import pytest

from paloc.errors import ConfigError, InputFileError
from paloc.io.map_loader import load_map, map_info

N = 3000


@pytest.fixture(scope="module")
def points() -> np.ndarray:
    """UTM-like coordinates (float32 would lose centimetres here)."""
    rng = np.random.default_rng(3)
    return rng.uniform(-40, 40, (N, 3)) + [500_000.0, 4_400_000.0, 50.0]


def write_pcd(path, pts, kind: str):
    """PCD via open3d; ascii by hand, since open3d prints only 10 significant digits."""
    if kind == "ascii":
        header = (
            "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 8 8 8 4\nTYPE F F F F\n"
            f"COUNT 1 1 1 1\nWIDTH {len(pts)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
            f"POINTS {len(pts)}\nDATA ascii\n"
        )
        rows = np.column_stack([pts, np.ones(len(pts))])
        np.savetxt(path, rows, fmt="%.6f", header=header.rstrip("\n"), comments="")
        return
    cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(pts))
    cloud.point.intensity = o3d.core.Tensor(np.ones((len(pts), 1), np.float32))
    o3d.t.io.write_point_cloud(str(path), cloud, compressed=kind == "binary_compressed")


@pytest.mark.parametrize("kind", ["ascii", "binary", "binary_compressed"])
def test_pcd_kinds(tmp_path, points, kind):
    path = tmp_path / f"map_{kind}.pcd"
    write_pcd(path, points, kind)
    assert f"DATA {kind}".encode() in path.read_bytes()[:400]
    loaded = load_map(path)
    assert loaded.points.dtype == np.float64 and loaded.points.shape == (N, 3)
    np.testing.assert_allclose(loaded.points, points, atol=1e-6 if kind == "ascii" else 0, rtol=0)
    assert loaded.info.format == f"pcd-{kind}"
    np.testing.assert_allclose(loaded.info.extent_min, points.min(0), atol=1e-6)
    np.testing.assert_allclose(loaded.info.size, np.ptp(points, axis=0), atol=1e-6)


def test_ply(tmp_path, points):
    path = tmp_path / "map.ply"
    o3d.t.io.write_point_cloud(str(path), o3d.t.geometry.PointCloud(o3d.core.Tensor(points)))
    loaded = load_map(path)
    np.testing.assert_array_equal(loaded.points, points)
    assert loaded.info.format == "ply"


def test_las_and_laz(tmp_path, points):
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = [0.001] * 3
    header.offsets = [500_000.0, 4_400_000.0, 0.0]
    las = laspy.LasData(header)
    las.x, las.y, las.z = points.T
    for suffix in ("las", "laz"):
        las.write(tmp_path / f"map.{suffix}")
        loaded = load_map(tmp_path / f"map.{suffix}")
        np.testing.assert_allclose(loaded.points, points, atol=0.0005 + 1e-9, rtol=0)
        assert loaded.info.format == suffix and loaded.info.count == N
    assert (tmp_path / "map.laz").stat().st_size < 0.8 * (tmp_path / "map.las").stat().st_size


def test_e57_with_two_scans(tmp_path, points):
    path = tmp_path / "map.e57"
    e57 = pye57.E57(str(path), mode="w")
    for part in (points[: N // 2], points[N // 2 :]):
        e57.write_scan_raw(
            {"cartesianX": part[:, 0], "cartesianY": part[:, 1], "cartesianZ": part[:, 2]}
        )
    e57.close()
    loaded = load_map(path)
    assert loaded.info.count == N and loaded.info.format == "e57"
    np.testing.assert_allclose(loaded.points, points, atol=1e-3)


def test_nan_rows_dropped_and_counted(tmp_path, points):
    pts = points.copy()
    pts[[0, 7]] = np.nan
    pts[9, 1] = np.inf
    path = tmp_path / "holes.pcd"
    write_pcd(path, pts, "binary")
    loaded = load_map(path)
    assert loaded.info.dropped == 3 and loaded.info.source_count == N
    np.testing.assert_array_equal(loaded.points, np.delete(points, [0, 7, 9], axis=0))


def test_crop_then_voxel(tmp_path, points):
    path = tmp_path / "map.ply"
    o3d.t.io.write_point_cloud(str(path), o3d.t.geometry.PointCloud(o3d.core.Tensor(points)))
    lo = np.array([500_000.0 - 10, 4_400_000.0 - 10, 30.0])
    hi = lo + [20, 20, 40]
    cropped = load_map(path, crop=(*lo, *hi))
    inside = np.all((points >= lo) & (points <= hi), axis=1)
    np.testing.assert_array_equal(cropped.points, points[inside])
    voxel = load_map(path, voxel=5.0, crop=(*lo, *hi))
    assert 0 < voxel.info.count < cropped.info.count and voxel.info.voxel == 5.0
    origin = cropped.points.min(axis=0) - 2.5  # open3d's grid: min bound less half a voxel
    occupied = np.unique(np.floor((cropped.points - origin) / 5.0), axis=0)
    assert voxel.info.count == len(occupied)  # one centroid per occupied voxel
    with pytest.raises(ConfigError, match="crop"):
        load_map(path, crop=(0, 0, 0, 1, 1, 1))
    with pytest.raises(ConfigError, match="crop"):
        load_map(path, crop=(1, 2, 3))
    with pytest.raises(ConfigError, match="voxel"):
        load_map(path, voxel=-1)


def test_empty_maps(tmp_path):
    pcd = tmp_path / "empty.pcd"
    pcd.write_text(
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        "WIDTH 0\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n"
    )
    with pytest.raises(InputFileError, match="empty.pcd: map has no points"):
        load_map(pcd)
    ply = tmp_path / "empty.ply"
    ply.write_text(
        "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
        "property float y\nproperty float z\nend_header\n"
    )
    with pytest.raises(InputFileError, match="map has no points"):
        load_map(ply)
    nan_only = tmp_path / "nan.pcd"
    write_pcd(nan_only, np.full((5, 3), np.nan), "binary")
    with pytest.raises(InputFileError, match="no finite points"):
        load_map(nan_only)


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("garbage.pcd", None, "not a PCD point cloud"),
        ("garbage.ply", None, "not a PLY file"),
        ("garbage.las", None, "not a LAS/LAZ file"),
        ("garbage.laz", None, "not a LAS/LAZ file"),
        ("garbage.e57", None, "not an E57 file"),
        ("mesh.ply", b"ply\nformat ascii 1.0\nelement face 0\nend_header\n", "no vertex"),
        ("image.pcd", b"\x89PNG\r\n\x1a\n" + bytes(200), "not a PCD"),
        ("fields.pcd", b"VERSION 0.7\nFIELDS a b\nPOINTS 1\nDATA ascii\n1 2\n", "no x/y/z"),
        ("notes.xyz", b"1 2 3\n", "unknown map format"),
        ("zero.pcd", b"", "empty file"),
    ],
)
def test_not_a_point_cloud(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(np.random.default_rng(0).bytes(5000) if content is None else content)
    with pytest.raises(InputFileError, match=message):
        load_map(path)


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("cut.pcd", "truncated PCD: compressed size"),  # binary_compressed, from its sizes
        ("cut_binary.pcd", "truncated PCD"),
        ("cut_ascii.pcd", "truncated PCD"),
        ("cut.ply", "truncated PLY"),  # open3d pads a cut PLY with zeros
        ("cut_ascii.ply", "truncated PLY"),
        ("cut.las", "truncated or corrupt LAS"),
        ("cut.laz", "truncated or corrupt LAS"),
    ],
)
def test_truncated_maps_are_detected(tmp_path, points, name, message):
    path = tmp_path / name
    if name.endswith(".pcd"):
        kind = {"cut.pcd": "binary_compressed", "cut_binary.pcd": "binary"}.get(name, "ascii")
        write_pcd(path, points, kind)
    elif name.endswith((".las", ".laz")):
        las = laspy.LasData(laspy.LasHeader(point_format=3, version="1.2"))
        las.x, las.y, las.z = points.T
        las.write(path)
    else:
        cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(points))
        o3d.t.io.write_point_cloud(str(path), cloud, write_ascii="ascii" in name)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputFileError, match=message):
        load_map(path)


def test_missing_file_and_map_info(tmp_path, points):
    with pytest.raises(InputFileError, match="no such file"):
        load_map(tmp_path / "none.pcd")
    path = tmp_path / "m.pcd"
    write_pcd(path, points, "binary")
    info = map_info(path)
    assert info.count == N and info.to_dict()["size"] == pytest.approx(np.ptp(points, 0))


def test_storage_precision_and_local_origin(tmp_path, points):
    """float64 PCD/PLY keep UTM coordinates exactly; LAS reports its scale as the step; a
    float32 map far from zero is read but warned about, naming the step it has there."""
    o3d.t.io.write_point_cloud(str(tmp_path / "f64.ply"), o3d.t.geometry.PointCloud(points))
    info = load_map(tmp_path / "f64.ply").info
    assert info.storage == "float64" and info.resolution_m < 1e-9 and not info.warnings
    # the local origin is the mean rounded to 100 m: here the box centre
    assert info.local_origin == (500_000.0, 4_400_000.0, 0.0)

    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = [0.001, 0.001, 0.0005], [500_000.0, 4_400_000.0, 0.0]
    las = laspy.LasData(header)
    las.x, las.y, las.z = points.T
    las.write(tmp_path / "map.las")
    info = load_map(tmp_path / "map.las").info
    assert info.resolution_m == 0.001 and "scale 0.001/0.001/0.0005" in info.storage
    assert "offset 500000/4.4e+06/0" in info.storage

    f32 = tmp_path / "f32.pcd"
    o3d.t.io.write_point_cloud(str(f32), o3d.t.geometry.PointCloud(points.astype(np.float32)))
    loaded = load_map(f32)
    assert loaded.info.storage == "float32" and loaded.info.resolution_m == 0.5
    (warning,) = loaded.info.warnings
    assert str(f32) in warning and "float32 steps are 500 mm" in warning
    assert np.abs(loaded.points - points).max() <= 0.25  # read as stored, to the float32 step

    near = tmp_path / "near.pcd"  # float32 near zero: fine, and no local origin
    o3d.t.io.write_point_cloud(
        str(near), o3d.t.geometry.PointCloud((points - points.mean(0)).astype(np.float32))
    )
    info = load_map(near).info
    assert info.storage == "float32" and not info.warnings and info.local_origin == (0, 0, 0)
