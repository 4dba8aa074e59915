"""Static transforms of a bag (``/tf_static``) and the LiDAR->IMU extrinsic composed from them.

Drivers state their extrinsics there rather than in a calibration file: the Ouster driver
publishes os_sensor -> os_lidar (yawed 180 deg, 36 mm up) and os_sensor -> os_imu (a few mm
off). A transform message with parent P and child C is the pose of C in P (p_P = T_PC p_C);
``T_imu_lidar`` is found by walking the tree from the IMU frame to the LiDAR frame through
their common ancestors, each edge used forwards or inverted.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from paloc.core.geometry import pose_from_quaternion

TF_STATIC = "/tf_static"


def _frame(name: str) -> str:
    return str(name).lstrip("/")  # tf1 frame ids often start with a slash


def transform_matrix(t) -> np.ndarray:
    """4x4 of a geometry_msgs/Transform."""
    q = t.rotation
    return pose_from_quaternion(
        [q.x, q.y, q.z, q.w], (t.translation.x, t.translation.y, t.translation.z)
    )


@dataclass(frozen=True)
class Lookup:
    T: np.ndarray  # T_target_source: source-frame points into the target frame
    path: list[str]  # frames walked, target first

    @property
    def label(self) -> str:
        return " <- ".join(self.path)


class TfTree:
    """Parent/child edges of static transforms; the last message for a child wins."""

    def __init__(self) -> None:
        self.parent: dict[str, tuple[str, np.ndarray]] = {}

    def add_message(self, msg) -> None:
        """A tf2_msgs/TFMessage."""
        for ts in msg.transforms:
            child, parent = _frame(ts.child_frame_id), _frame(ts.header.frame_id)
            if child and parent and child != parent:
                self.parent[child] = (parent, transform_matrix(ts.transform))

    def __len__(self) -> int:
        return len(self.parent)

    @property
    def frames(self) -> set[str]:
        return set(self.parent) | {p for p, _ in self.parent.values()}

    def lookup(self, target: str, source: str) -> Lookup | None:
        """T_target_source, or None when the frames are not connected."""
        target, source = _frame(target), _frame(source)
        if target == source:
            return Lookup(np.eye(4), [target])
        edges: dict[str, list[tuple[str, np.ndarray]]] = {}
        for child, (parent, T) in self.parent.items():
            edges.setdefault(parent, []).append((child, T))  # parent -> child: T_parent_child
            edges.setdefault(child, []).append((parent, np.linalg.inv(T)))
        # breadth-first from the target; T maps the reached frame into the target frame
        seen = {target: (np.eye(4), [target])}
        queue = deque([target])
        while queue:
            frame = queue.popleft()
            T, path = seen[frame]
            for nxt, T_edge in edges.get(frame, ()):
                if nxt not in seen:
                    seen[nxt] = (T @ T_edge, [*path, nxt])
                    queue.append(nxt)
        if source not in seen:
            return None
        T, path = seen[source]
        return Lookup(T, path)
