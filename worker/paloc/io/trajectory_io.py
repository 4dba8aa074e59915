"""Trajectory files: TUM, KITTI (+ times file), EuRoC CSV, and pose topics in ROS1/ROS2 bags.

Every reader returns a :class:`~paloc.core.trajectory.Trajectory` or raises
:class:`~paloc.errors.InputFileError` naming the file, the line and the problem, so a user can
fix the file instead of debugging a traceback. Text parsing is strict: a wrong column count or
a non-number is an error, never a silently skipped line (blank lines and ``#`` comments are
the only lines ignored).
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paloc.core.trajectory import Trajectory, TrajectoryError
from paloc.errors import InputFileError

FORMATS = ("tum", "kitti", "euroc", "bag")
BAG_SUFFIXES = (".bag", ".mcap", ".db3")


@dataclass
class _Table:
    """Parsed numbers of a text file, with the text kept to name a row's line on demand."""

    values: np.ndarray  # (N, C) float64
    text: str

    def line(self, row: int) -> int:
        """1-based line number of data row ``row``; only error messages need it."""
        n = -1
        for number, raw in enumerate(self.text.splitlines(), start=1):
            line = raw.strip()
            if line and not line.startswith("#"):
                n += 1
                if n == row:
                    return number
        raise IndexError(row)


def _read_table(
    path: Path, columns: int | tuple[int, ...], what: str, min_columns: int | None = None
) -> _Table:
    """Numbers from a whitespace/comma separated file.

    ``columns`` is the accepted column count(s); with ``min_columns`` any count >= it is
    accepted and only the first ``min_columns`` values are kept (EuRoC has extra state columns).
    A well-formed file is parsed by numpy's C reader; anything it does not take goes through
    the line-by-line parser, which finds and names the offending line.
    """
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(path, f"cannot read: {exc}") from exc
    accepted = (columns,) if isinstance(columns, int) else columns
    keep = min_columns or max(accepted)
    values = _parse_fast(text, accepted, min_columns)
    if values is None:
        values = _parse_strict(path, text, accepted, min_columns, what)
    return _Table(values[:, :keep], text)


def _parse_fast(text: str, accepted: tuple[int, ...], min_columns: int | None) -> np.ndarray | None:
    """The whole table at C speed, or None if anything is unusual (the strict parser then runs)."""
    if "#" in text and not _comments_are_whole_lines(text):
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # numpy only warns on a file without data
            data = np.loadtxt(
                io.StringIO(text.replace(",", " ") if "," in text else text),
                dtype=np.float64,
                comments="#",
                ndmin=2,
            )
    except (ValueError, UserWarning):
        return None
    n = data.shape[1]
    if (min_columns is not None and n < min_columns) or (min_columns is None and n not in accepted):
        return None
    return data if np.isfinite(data).all() else None


def _comments_are_whole_lines(text: str) -> bool:
    """True when every ``#`` starts a line (after blanks): the only comments the format has."""
    i = text.find("#")
    while i >= 0:
        start = text.rfind("\n", 0, i) + 1
        if text[start:i].strip():
            return False
        end = text.find("\n", i)
        if end < 0:
            return True
        i = text.find("#", end)
    return True


def _parse_strict(
    path: Path, text: str, accepted: tuple[int, ...], min_columns: int | None, what: str
) -> np.ndarray:
    """Line by line; raises on the first bad line, naming it (blank and # lines skipped)."""
    rows: list[list[float]] = []
    keep = min_columns or max(accepted)
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        n = len(parts)
        if (min_columns is not None and n < min_columns) or (
            min_columns is None and n not in accepted
        ):
            expected = f"at least {min_columns}" if min_columns else " or ".join(map(str, accepted))
            raise InputFileError(path, f"line {number}: {n} values, expected {expected} for {what}")
        try:
            values = [float(p) for p in parts[:keep]]
        except ValueError:
            bad = next(p for p in parts[:keep] if not _is_float(p))
            raise InputFileError(path, f"line {number}: {bad!r} is not a number ({what})") from None
        if not all(np.isfinite(values)):
            raise InputFileError(path, f"line {number}: non-finite value (NaN or inf)")
        rows.append(values)
    if not rows:
        raise InputFileError(path, f"no poses found (expected {what})")
    return np.asarray(rows, dtype=np.float64)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _build(
    path: Path, t: np.ndarray, positions: np.ndarray, quats_xyzw: np.ndarray, table: _Table | None
) -> Trajectory:
    """Construct, turning a validation failure into a file error that names the line.

    Repeated stamps are accepted and kept, as evo keeps them (``Trajectory.repeated_stamps``
    counts them for the report); a stamp earlier than the one before is refused: evo would
    fall back to pairing by brute force, and the file is out of order, which is a recording
    error to fix, not a convention.
    """

    def where(i: int) -> str:
        return f"line {table.line(i)}" if table is not None else f"pose {i}"

    norms = np.linalg.norm(quats_xyzw, axis=1)
    bad = norms < 1e-6
    if bad.any():
        raise InputFileError(path, f"{where(int(np.argmax(bad)))}: zero quaternion")
    if len(t) > 1:
        back = t[1:] < t[:-1]
        if back.any():
            i = int(np.argmax(back)) + 1
            raise InputFileError(
                path,
                f"{where(i)}: timestamp {t[i]:.9f} s is before the previous "
                f"{t[i - 1]:.9f} s (timestamps must not decrease; "
                f"{int(back.sum())} such steps)",
            )
    try:
        return Trajectory(t, positions, quats_xyzw, source=str(path))
    except TrajectoryError as exc:
        raise InputFileError(path, exc.problem) from exc


def read_tum(path: str | Path) -> Trajectory:
    """TUM: ``t x y z qx qy qz qw`` per line, seconds."""
    path = Path(path)
    table = _read_table(path, 8, "TUM 't x y z qx qy qz qw'")
    data = table.values
    return _build(path, data[:, 0], data[:, 1:4], data[:, 4:8], table)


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
    data = _read_table(times_path, 1, "one timestamp in seconds per line").values
    if len(data) != n:
        raise InputFileError(times_path, f"{len(data)} timestamps for {n} poses in {poses_path}")
    return data[:, 0]


def read_kitti(path: str | Path, times_path: str | Path | None = None) -> Trajectory:
    """KITTI: a row-major 3x4 matrix per line. Without a times file, t = frame index (s)."""
    path = Path(path)
    table = _read_table(path, 12, "KITTI 3x4 row-major pose (12 values)")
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
    return _build(path, t, T[:, :3, 3], quats, table)


def write_kitti(path: str | Path, traj: Trajectory, times_path: str | Path | None = None) -> None:
    """KITTI poses, and the timestamps to ``times_path`` if given (KITTI drops them otherwise)."""
    T = traj.matrices()[:, :3, :].reshape(-1, 12)
    np.savetxt(path, T, fmt="%.12g")
    if times_path is not None:
        np.savetxt(times_path, traj.timestamps, fmt="%.9f")


def read_euroc(path: str | Path) -> Trajectory:
    """EuRoC ground-truth CSV: ``t[ns], px, py, pz, qw, qx, qy, qz, ...`` (extras ignored)."""
    path = Path(path)
    table = _read_table(
        path, 8, "EuRoC 'timestamp[ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z'", min_columns=8
    )
    data = table.values
    # float seconds carry ~0.2 us at epoch scale, the same precision as any float time here
    t = data[:, 0] / 1e9
    quats = data[:, [5, 6, 7, 4]]
    return _build(path, t, data[:, 1:4], quats, table)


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


_POSE_TYPES = {
    "nav_msgs/msg/Odometry": lambda m: m.pose.pose,
    "geometry_msgs/msg/PoseStamped": lambda m: m.pose,
    "geometry_msgs/msg/PoseWithCovarianceStamped": lambda m: m.pose.pose,
}
_TF_TYPES = ("tf2_msgs/msg/TFMessage",)
_TRANSFORM_TYPES = ("geometry_msgs/msg/TransformStamped",)


def parse_topic_spec(spec: str) -> tuple[str, str | None, str | None]:
    """``/topic`` or, for TF, ``/tf:PARENT:CHILD`` -> (topic, parent, child)."""
    parts = spec.split(":")
    if len(parts) == 1:
        return spec, None, None
    if len(parts) == 3 and all(parts):
        return parts[0], parts[1].strip("/"), parts[2].strip("/")
    raise InputFileError(spec, "topic must be '/topic' or '/tf:PARENT_FRAME:CHILD_FRAME'")


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def read_bag_trajectory(path: str | Path, topic: str | None) -> Trajectory:
    """Poses from a ROS1 .bag or ROS2 bag (directory, .db3 or .mcap) via rosbags AnyReader.

    Odometry, PoseStamped and PoseWithCovarianceStamped are read from ``topic``; TF
    (``/tf:PARENT:CHILD``, also ``/tf_static``) keeps only direct PARENT->CHILD transforms,
    no chaining. Times are the message header stamps, the time the pose refers to.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if topic is None:
        raise InputFileError(
            path, "a bag needs a pose topic (e.g. --est-topic /odom or /tf:map:base_link)"
        )
    name, parent, child = parse_topic_spec(topic)
    bag_path = (
        path.parent
        if path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").exists()
        else path
    )
    try:
        reader = AnyReader([bag_path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for unreadable bags
        raise InputFileError(path, f"cannot open bag: {exc}") from exc
    try:
        conns = [c for c in reader.connections if c.topic == name]
        if not conns:
            pose_topics = sorted(
                {
                    f"{c.topic} ({c.msgtype})"
                    for c in reader.connections
                    if c.msgtype in _POSE_TYPES
                    or c.msgtype in _TF_TYPES
                    or c.msgtype in _TRANSFORM_TYPES
                }
            )
            raise InputFileError(
                path, f"topic {name!r} not in bag; pose topics: {', '.join(pose_topics) or 'none'}"
            )
        msgtype = conns[0].msgtype
        is_tf = msgtype in _TF_TYPES
        if msgtype not in _POSE_TYPES and not is_tf and msgtype not in _TRANSFORM_TYPES:
            raise InputFileError(
                path,
                f"topic {name!r} has type {msgtype}, not a pose type "
                f"({', '.join([*_POSE_TYPES, *_TF_TYPES])})",
            )
        if is_tf and (parent is None or child is None):
            raise InputFileError(path, f"TF topic {name!r} needs frames: {name}:PARENT:CHILD")
        t, pos, quat = [], [], []
        seen_pairs: set[str] = set()
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if is_tf or conn.msgtype in _TRANSFORM_TYPES:
                transforms = msg.transforms if is_tf else [msg]
                for tf in transforms:
                    p, c = tf.header.frame_id.strip("/"), tf.child_frame_id.strip("/")
                    seen_pairs.add(f"{p}:{c}")
                    if is_tf and (p != parent or c != child):
                        continue
                    tr, q = tf.transform.translation, tf.transform.rotation
                    t.append(_stamp(tf.header))
                    pos.append((tr.x, tr.y, tr.z))
                    quat.append((q.x, q.y, q.z, q.w))
            else:
                pose = _POSE_TYPES[conn.msgtype](msg)
                t.append(_stamp(msg.header))
                pos.append((pose.position.x, pose.position.y, pose.position.z))
                o = pose.orientation
                quat.append((o.x, o.y, o.z, o.w))
    finally:
        reader.close()
    if not t:
        extra = f"; frame pairs present: {', '.join(sorted(seen_pairs))}" if seen_pairs else ""
        raise InputFileError(path, f"no poses on {topic!r}{extra}")
    order = np.argsort(np.asarray(t), kind="stable")  # bag order is receive time, not stamp
    t_arr = np.asarray(t)[order]
    return _build(
        Path(f"{path}:{topic}"), t_arr, np.asarray(pos)[order], np.asarray(quat)[order], None
    )
