"""Parse serialized ``sensor_msgs/Imu`` messages in numpy blocks instead of one by one.

A bag holds hundreds of IMU messages per second; deserializing each one costs more than the
rest of reading it. Their layout depends only on the frame_id length, so a block of messages
of one length is read as a 2-D byte array at fixed offsets, checked against rosbags'
deserializer on its first and last message, and falls back to deserializing when it does not
fit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from paloc.io.message_stamps import header_stamp_ns

IMU = "sensor_msgs/msg/Imu"


def imu_offsets(first: np.ndarray, ros1: bool) -> tuple[int, int, int, int] | None:
    """(stamp, frame_id length, angular_velocity, linear_acceleration) byte offsets of a
    serialized sensor_msgs/Imu, which depend only on its frame_id length; None for
    big-endian CDR.

    ROS1: seq, sec, nsec, strlen, chars, then unaligned float64s. CDR: a 4-byte encapsulation
    header, sec, nanosec, strlen, chars with NUL, then float64s aligned to 8 from byte 4.
    After the header: orientation (32 B), its covariance (72), angular_velocity (24),
    its covariance (72), linear_acceleration.
    """
    if len(first) < 16 or (not ros1 and first[1] != 1):
        return None
    chars = int(first[12:16].view("<u4")[0])
    body = 16 + chars if ros1 else 4 + (12 + chars + 7) // 8 * 8
    return 4, 12, body + 104, body + 200


def _imu_row_matches(msg: Any, stamp: int, acc: np.ndarray, gyr: np.ndarray) -> bool:
    la, av = msg.linear_acceleration, msg.angular_velocity
    return (
        stamp == header_stamp_ns(msg, -1)
        and acc.tolist() == [la.x, la.y, la.z]
        and gyr.tolist() == [av.x, av.y, av.z]
    )


def imu_block(
    raws: list[bytes], ros1: bool, reader: Any, msgtype: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps ns, acc, gyr) of serialized Imu messages.

    Vectorised when all have one length and frame_id length and the first one parses the same
    as rosbags' deserializer; otherwise each message is deserialized.
    """
    first = np.frombuffer(raws[0], np.uint8)
    offsets = imu_offsets(first, ros1) if msgtype == IMU else None
    if offsets is not None and all(len(r) == len(first) for r in raws):
        buf = np.frombuffer(b"".join(raws), np.uint8).reshape(len(raws), len(first))
        stamp, strlen, gyr_at, acc_at = offsets
        if acc_at + 24 <= buf.shape[1] and np.all(
            buf[:, strlen : strlen + 4] == first[strlen : strlen + 4]
        ):
            secs = np.ascontiguousarray(buf[:, stamp : stamp + 8]).view("<u4").astype(np.int64)
            stamps = secs[:, 0] * 1_000_000_000 + secs[:, 1]
            gyr = np.ascontiguousarray(buf[:, gyr_at : gyr_at + 24]).view("<f8")
            acc = np.ascontiguousarray(buf[:, acc_at : acc_at + 24]).view("<f8")
            if all(
                _imu_row_matches(reader.deserialize(raws[i], msgtype), stamps[i], acc[i], gyr[i])
                for i in (0, len(raws) - 1)
            ):
                return stamps, acc, gyr
    stamps = np.empty(len(raws), np.int64)
    acc, gyr = np.empty((len(raws), 3)), np.empty((len(raws), 3))
    for i, raw in enumerate(raws):
        msg = reader.deserialize(raw, msgtype)
        la, av = msg.linear_acceleration, msg.angular_velocity
        stamps[i] = header_stamp_ns(msg, 0)
        acc[i] = (la.x, la.y, la.z)
        gyr[i] = (av.x, av.y, av.z)
    return stamps, acc, gyr
