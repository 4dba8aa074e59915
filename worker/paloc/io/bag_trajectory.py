"""Trajectories from pose topics of ROS1/ROS2 bags: Odometry, PoseStamped, TF.

A SLAM result is often only in a bag. This reads one pose topic (or one direct TF
PARENT->CHILD transform, no chaining) with rosbags' ``AnyReader``, at the header stamps, the
times the poses refer to.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from paloc.core.trajectory import Trajectory
from paloc.errors import InputFileError
from paloc.io.trajectory_checks import checked_trajectory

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
    return checked_trajectory(
        Path(f"{path}:{topic}"), t_arr, np.asarray(pos)[order], np.asarray(quat)[order], None
    )
