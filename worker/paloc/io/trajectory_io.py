"""Trajectory files: TUM, KITTI (+ times file), EuRoC CSV, and pose topics in ROS1/ROS2 bags.

Every reader returns a :class:`~paloc.core.trajectory.Trajectory` or raises
:class:`~paloc.errors.InputFileError` naming the file, the line and the problem, so a user can
fix the file instead of debugging a traceback. Text parsing is strict: a wrong column count or
a non-number is an error, never a silently skipped line (blank lines and ``#`` comments are
the only lines ignored). The tables are parsed by ``text_tables``, the poses checked by
``trajectory_checks``; bag topics are read by ``bag_trajectory``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from paloc.core.trajectory import Trajectory
from paloc.errors import InputFileError
from paloc.io.bag_trajectory import read_bag_trajectory
from paloc.io.text_tables import read_table
from paloc.io.trajectory_checks import checked_trajectory

FORMATS = ("tum", "kitti", "euroc", "bag")
BAG_SUFFIXES = (".bag", ".mcap", ".db3")


def read_tum(path: str | Path) -> Trajectory:
    """TUM: ``t x y z qx qy qz qw`` per line, seconds."""
    path = Path(path)
    table = read_table(path, 8, "TUM 't x y z qx qy qz qw'")
    data = table.values
    return checked_trajectory(path, data[:, 0], data[:, 1:4], data[:, 4:8], table)


def write_tum(path: str | Path, traj: Trajectory) -> None:
    """TUM with full float precision (timestamps to the nanosecond)."""
    data = np.column_stack([traj.timestamps, traj.positions, traj.quaternions])
    np.savetxt(path, data, fmt=["%.9f"] + ["%.12g"] * 7, header="t x y z qx qy qz qw")


def _ns_text(ns: int) -> str:
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def write_tum_ns(
    path: str | Path, stamps_ns: np.ndarray, positions: np.ndarray, quaternions: np.ndarray
) -> None:
    """TUM from integer nanosecond stamps, written digit for digit (no float rounding of a
    stamp; seconds since 1970 in float64 are only good to ~0.2 us), positions to the nanometre
    and xyzw quaternions to 12 decimals, no header: the simulator's exact ground truth."""
    with open(path, "w") as f:
        for ns, pp, qq in zip(stamps_ns.tolist(), positions, quaternions, strict=True):
            f.write(
                f"{_ns_text(ns)} {pp[0]:.9f} {pp[1]:.9f} {pp[2]:.9f} "
                f"{qq[0]:.12f} {qq[1]:.12f} {qq[2]:.12f} {qq[3]:.12f}\n"
            )


def _read_times(times_path: Path, n: int, poses_path: Path) -> np.ndarray:
    data = read_table(times_path, 1, "one timestamp in seconds per line").values
    if len(data) != n:
        raise InputFileError(times_path, f"{len(data)} timestamps for {n} poses in {poses_path}")
    return data[:, 0]


def read_kitti(path: str | Path, times_path: str | Path | None = None) -> Trajectory:
    """KITTI: a row-major 3x4 matrix per line. Without a times file, t = frame index (s)."""
    path = Path(path)
    table = read_table(path, 12, "KITTI 3x4 row-major pose (12 values)")
    data = table.values
    T = np.zeros((len(data), 4, 4))
    T[:, :3, :] = data.reshape(-1, 3, 4)
    T[:, 3, 3] = 1.0
    R = T[:, :3, :3]
    err = np.abs(np.einsum("nij,nkj->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    if (err > 1e-3).any():
        i = int(np.argmax(err > 1e-3))
        raise InputFileError(
            path,
            f"line {table.line(i)}: rotation part is not orthonormal (|R R^T - I| = {err[i]:.3g})",
        )
    t = (
        _read_times(Path(times_path), len(data), path)
        if times_path is not None
        else np.arange(len(data), dtype=np.float64)
    )
    from scipy.spatial.transform import Rotation  # KITTI only (paloc.core.geometry)

    quats = Rotation.from_matrix(R).as_quat()
    return checked_trajectory(path, t, T[:, :3, 3], quats, table)


def write_kitti(path: str | Path, traj: Trajectory, times_path: str | Path | None = None) -> None:
    """KITTI poses, and the timestamps to ``times_path`` if given (KITTI drops them otherwise)."""
    T = traj.matrices()[:, :3, :].reshape(-1, 12)
    np.savetxt(path, T, fmt="%.12g")
    if times_path is not None:
        np.savetxt(times_path, traj.timestamps, fmt="%.9f")


def read_euroc(path: str | Path) -> Trajectory:
    """EuRoC ground-truth CSV: ``t[ns], px, py, pz, qw, qx, qy, qz, ...`` (extras ignored)."""
    path = Path(path)
    table = read_table(
        path, 8, "EuRoC 'timestamp[ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z'", min_columns=8
    )
    data = table.values
    # float seconds carry ~0.2 us at epoch scale, the same precision as any float time here
    t = data[:, 0] / 1e9
    quats = data[:, [5, 6, 7, 4]]
    return checked_trajectory(path, t, data[:, 1:4], quats, table)


def detect_format(path: str | Path) -> str:
    """Guess the format from the extension, and for ``.txt`` from the column count."""
    path = Path(path)
    suffix = path.suffix.lower()
    if path.is_dir() or suffix in BAG_SUFFIXES:
        return "bag"
    if suffix == ".csv":
        return "euroc"
    if suffix == ".kitti":
        return "kitti"
    if suffix == ".tum":
        return "tum"
    try:
        with path.open() as fh:
            for raw in fh:
                line = raw.strip()
                if line and not line.startswith("#"):
                    n = len(line.replace(",", " ").split())
                    if n == 12:
                        return "kitti"
                    if n == 8:
                        return "tum"
                    raise InputFileError(
                        path,
                        f"cannot tell the format: first data line has {n} "
                        "values (TUM has 8, KITTI 12); pass the format",
                    )
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(path, f"cannot read: {exc}") from exc
    raise InputFileError(path, "empty file: no poses found")


def read_trajectory(
    path: str | Path,
    fmt: str = "auto",
    topic: str | None = None,
    times_path: str | Path | None = None,
) -> Trajectory:
    """Read any supported trajectory; ``topic`` selects the pose topic in a bag."""
    path = Path(path)
    if not path.exists():
        raise InputFileError(path, "file not found")
    fmt = detect_format(path) if fmt == "auto" else fmt.lower()
    if fmt == "tum":
        return read_tum(path)
    if fmt == "kitti":
        return read_kitti(path, times_path)
    if fmt == "euroc":
        return read_euroc(path)
    if fmt == "bag":
        return read_bag_trajectory(path, topic)
    raise InputFileError(path, f"unknown trajectory format {fmt!r}; choose one of {FORMATS}")


def write_trajectory(path: str | Path, traj: Trajectory, fmt: str = "tum") -> None:
    if fmt == "tum":
        write_tum(path, traj)
    elif fmt == "kitti":
        write_kitti(path, traj, Path(path).with_suffix(".times.txt"))
    else:
        raise InputFileError(path, f"cannot write format {fmt!r}; choose tum or kitti")
