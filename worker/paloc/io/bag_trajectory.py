"""Trajectories from pose topics of ROS1/ROS2 bags: Odometry, PoseStamped, TF.

A SLAM result is often only in a bag. This reads one pose topic (or one direct TF
PARENT->CHILD transform, no chaining) with rosbags' ``AnyReader``, at the header stamps, the
times the poses refer to.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from paloc.core.trajectory import Trajectory
from paloc.errors import InputFileError
from paloc.io.trajectory_checks import checked_trajectory

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader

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
    path = Path(path)
    if topic is None:
        raise InputFileError(
            path, "a bag needs a pose topic (e.g. --est-topic /odom or /tf:map:base_link)"
        )
    name, parent, child = parse_topic_spec(topic)
    reader = _open(path)
    seen_pairs: set[str] = set()
    try:
        conns, is_tf = _pose_connections(reader, path, name, parent, child)
        poses = list(_stamped_poses(reader, conns, is_tf, (parent, child), seen_pairs))
    finally:
        reader.close()
    if not poses:
        extra = f"; frame pairs present: {', '.join(sorted(seen_pairs))}" if seen_pairs else ""
        raise InputFileError(path, f"no poses on {topic!r}{extra}")
    t, pos, quat = (np.asarray(column) for column in zip(*poses, strict=True))
    order = np.argsort(t, kind="stable")  # bag order is receive time, not stamp
    return checked_trajectory(Path(f"{path}:{topic}"), t[order], pos[order], quat[order], None)


def _open(path: Path) -> AnyReader:
    """rosbags' AnyReader on the bag (a ROS2 bag's directory when given its storage file)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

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
    return reader


def _pose_connections(
    reader: AnyReader, path: Path, name: str, parent: str | None, child: str | None
) -> tuple[list, bool]:
    """The connections of topic ``name`` and whether it is TF; errors list what there is."""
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
    return conns, is_tf


Pose = tuple[float, tuple[float, float, float], tuple[float, float, float, float]]


def _stamped_poses(
    reader: AnyReader,
    conns: list,
    is_tf: bool,
    frames: tuple[str | None, str | None],
    seen_pairs: set[str],
) -> Iterator[Pose]:
    """(stamp, position, quaternion xyzw) of each pose on ``conns``, in bag order; TF keeps
    only the ``frames`` PARENT->CHILD transforms, adding every pair it sees to ``seen_pairs``."""
    for conn, _, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, conn.msgtype)
        if is_tf or conn.msgtype in _TRANSFORM_TYPES:
            for tf in msg.transforms if is_tf else [msg]:
                pair = (tf.header.frame_id.strip("/"), tf.child_frame_id.strip("/"))
                seen_pairs.add(":".join(pair))
                if is_tf and pair != frames:
                    continue
                tr, q = tf.transform.translation, tf.transform.rotation
                yield _stamp(tf.header), (tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w)
        else:
            pose = _POSE_TYPES[conn.msgtype](msg)
            p, o = pose.position, pose.orientation
            yield _stamp(msg.header), (p.x, p.y, p.z), (o.x, o.y, o.z, o.w)
