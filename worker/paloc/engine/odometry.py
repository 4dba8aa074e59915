"""Front-end LiDAR odometry, loosely coupled to the graph: relative poses + deskewed scans.

``KissOdometry`` drives KISS-ICP's registration (``kiss_front_end.py``, in line or ahead of
the back end in a child process: ``front_end_process.py``) and deskews each sweep for the back
end with the back end's state; all in the body (IMU) frame so the poses are body poses.
``ExternalOdometry`` replays odometry recorded in the bag instead.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, TypeAlias

import numpy as np

from paloc.core.arrays import BoolArray, FloatArray
from paloc.core.geometry import pose_from_quaternion
from paloc.engine.config import OdometryConfig
from paloc.engine.deskew import deskew
from paloc.engine.imu_motion import ImuMotion
from paloc.io.types import ImuData, Scan

if TYPE_CHECKING:
    from paloc.engine.frame_clouds import PendingCloud
    from paloc.engine.kiss_front_end import FrontEndStep
    from paloc.io.bag_reader import SequenceReader


@dataclass
class OdometryStep:
    stamp: float
    T: FloatArray  # 4x4 body pose in the odometry frame at ``stamp`` (sweep start)
    points: FloatArray  # deskewed scan, body frame at ``stamp`` (float64)
    seq: int = -1  # the sweep's number in its pass (front ends that number them)


# what ``frames()`` yields per sweep: the scan, its points within range, and the call that
# computes its step (None: too few points to register)
FrameItem: TypeAlias = tuple[Scan, int, Callable[[], OdometryStep] | None]


class FrontEndRunner(Protocol):
    """Where the KISS-ICP front end runs: ``front_end_process.InlineFrontEnd`` (in line) or
    ``front_end_process.FrontEndProcess`` (a child process)."""

    def begin(self) -> None: ...

    def submit(self, seq: int, stamp: float, points: FloatArray, times: FloatArray) -> None: ...

    def result(self, seq: int) -> FrontEndStep: ...

    def reset(self, after: int) -> None: ...

    def map_share(
        self, seq: int, points: FloatArray, voxel: float, max_points: int
    ) -> np.ndarray | PendingCloud: ...


class Odometry(Protocol):
    """A pass's front end as the pass uses it: ``KissOdometry`` or ``ExternalOdometry``."""

    def reset(self) -> None: ...

    def set_velocity(self, v_body: FloatArray | None) -> None: ...

    def set_imu_state(
        self,
        stamp: float,
        velocity_body: FloatArray,
        gravity_body: FloatArray,
        acc_bias: FloatArray,
        gyr_bias: FloatArray,
    ) -> None: ...

    def map_share(
        self, step: OdometryStep, voxel: float, max_points: int
    ) -> np.ndarray | PendingCloud: ...

    def frames(
        self, reader: SequenceReader, start: float | None, stop: float | None
    ) -> Iterator[FrameItem]: ...


def valid_points(points: np.ndarray, min_range: float, max_range: float) -> int:
    """Points of a sweep within the range limits (a sweep with too few is skipped); squared
    ranges, as the front end's own filter compares them."""
    pts = np.asarray(points)
    sq = np.einsum("ij,ij->i", pts, pts) if len(pts) else np.zeros(0)
    return int(np.count_nonzero((sq > min_range**2) & (sq < max_range**2)))


class KissOdometry:
    """The KISS-ICP front end as a pass sees it: sweeps filtered here and registered by a
    ``KissFrontEnd`` (in line, or in a child process that runs ahead: ``front_end_process``),
    then deskewed for the back end with the back end's state (IMU propagation from its last
    estimate, its velocity), so that the map factor registers the best-deskewed sweep."""

    def __init__(
        self,
        cfg: OdometryConfig,
        T_imu_lidar: FloatArray,
        min_range: float,
        max_range: float,
        imu: ImuData | None = None,
        max_points: int = 40_000,
        min_points: int = 1,
        runner: FrontEndRunner | None = None,
        release: Callable[[], None] | None = None,
        clipped: BoolArray | None = None,
    ) -> None:
        """``clipped`` (M,): IMU samples whose specific force is saturated (kept as clipped);
        a sweep with any is deskewed with the back end's velocity and the gyro instead."""
        from paloc.engine.front_end_process import InlineFrontEnd
        from paloc.engine.kiss_front_end import KissFrontEnd

        if runner is None:
            runner = InlineFrontEnd(KissFrontEnd(cfg, T_imu_lidar, min_range, max_range, imu))
        runner.begin()
        self.runner: FrontEndRunner | None = runner
        self.release = release
        self.cfg = cfg
        self.T_imu_lidar = T_imu_lidar
        self.imu = imu if imu is not None and len(imu) > 1 else None
        self.clipped = clipped if clipped is not None and clipped.any() else None
        self.min_range, self.max_range = min_range, max_range
        self.max_points, self.min_points = max_points, min_points
        self.velocity_hint: FloatArray | None = None
        self.imu_state: tuple[float, FloatArray, FloatArray, FloatArray, FloatArray] | None = None
        self.submitted = 0
        self.consumed = -1

    def reset(self) -> None:
        """Start again from an empty local map (its poses are in a new frame from here on):
        after the front end disagreed with the IMU several frames in a row, its local map
        holds scans registered at wrong poses and every later registration would inherit
        them."""
        if self.runner is not None:
            self.runner.reset(self.consumed)

    def set_velocity(self, v_body: FloatArray | None) -> None:
        """Body-frame velocity from the back end (IMU + map), used for the next deskew instead
        of the front end's own: where the scan is degenerate the front end's velocity is wrong
        along the degenerate axis, and a wrong deskew velocity shifts the scan the map factor
        registers (1.25 m/s walking: 0.3 m/s error = 1.5 cm). The registration's prediction
        keeps the front end's own velocity: feeding the back end's in would make the odometry
        echo the back end's estimate along exactly the axis nothing else observes."""
        self.velocity_hint = None if v_body is None else np.asarray(v_body, dtype=float)

    def set_imu_state(
        self,
        stamp: float,
        velocity_body: FloatArray,
        gravity_body: FloatArray,
        acc_bias: FloatArray,
        gyr_bias: FloatArray,
    ) -> None:
        """The back end's state at ``stamp``: the next sweep is deskewed by propagating it
        through the IMU samples (``imu_motion.py``) instead of a constant velocity."""
        self.imu_state = (stamp, velocity_body, gravity_body, acc_bias, gyr_bias)

    def _imu_motion(self, stamp: float, t_end: float) -> ImuMotion | None:
        if self.imu_state is None or not self.cfg.deskew:
            return None
        t0, v, g, ba, bg = self.imu_state
        if not (t0 <= stamp and t_end - t0 < 1.0):
            return None
        if self.clipped is not None:  # a clipped vibration reads 5 m/s^2 off: 2 cm per sweep
            assert self.imu is not None  # the clipped samples are the IMU's
            i0, i1 = np.searchsorted(self.imu.t, [t0, t_end])
            if self.clipped[max(i0 - 1, 0) : i1 + 1].any():
                return None
        return ImuMotion.propagate(self.imu, t0, t_end, v, g, ba, bg)

    def frames(
        self, reader: SequenceReader, start: float | None, stop: float | None
    ) -> Iterator[FrameItem]:
        """(scan, its points within range, compute-the-step) per sweep. Sweeps are handed to
        the front end a few ahead
        (``LOOKAHEAD``) so that a child process registers them while the back end works;
        sweeps with fewer than ``min_points`` valid points are not registered (the pass skips
        them)."""
        from collections import deque

        from paloc.engine.front_end_process import LOOKAHEAD

        window: deque[tuple[int, Scan] | tuple[int, Scan, int, FloatArray, FloatArray]] = deque()
        try:
            for scan in reader.scans(start=start, stop=stop):
                pts, times, valid = self._in_range(scan)
                usable = valid >= self.min_points
                window.append((valid, *self._submit(scan, pts, times)) if usable else (valid, scan))
                if len(window) > LOOKAHEAD:
                    yield self._frame(*window.popleft())
            while window:
                yield self._frame(*window.popleft())
        finally:
            self.close()

    def step(self, scan: Scan) -> OdometryStep:
        """Register one sweep now (callers that drive the front end scan by scan)."""
        return self._step(*self._submit(scan, *self._in_range(scan)[:2]))

    def close(self) -> None:
        """Hand a shared front-end process back (a later pass may use it)."""
        if self.release is not None:
            self.release()
            self.release, self.runner = None, None

    def _in_range(self, scan: Scan) -> tuple[FloatArray, FloatArray, int]:
        """The sweep's points within range (thinned to ``max_points``), their times, and how
        many were within range (``valid_points``)."""
        raw = np.asarray(scan.points)
        sq = np.einsum("ij,ij->i", raw, raw) if len(raw) else np.zeros(0)
        keep = np.flatnonzero((sq > self.min_range**2) & (sq < self.max_range**2))
        valid = len(keep)
        if valid > self.max_points:  # stride: keeps the beam/time spread of the sweep
            keep = keep[np.linspace(0, valid - 1, self.max_points).astype(np.int64)]
        return raw[keep].astype(np.float64), scan.times[keep], valid

    def _submit(
        self, scan: Scan, pts: FloatArray, times: FloatArray
    ) -> tuple[Scan, int, FloatArray, FloatArray]:
        seq = self.submitted
        self.submitted += 1
        assert self.runner is not None  # handed back by close()
        self.runner.submit(seq, scan.stamp, pts, times)
        return scan, seq, pts, times

    def _frame(
        self,
        valid: int,
        scan: Scan,
        seq: int | None = None,
        pts: FloatArray | None = None,
        times: FloatArray | None = None,
    ) -> FrameItem:
        """``seq``, ``pts``, ``times``: what ``_submit`` gave; none of them: not submitted."""
        if seq is None or pts is None or times is None:
            return scan, valid, None
        return scan, valid, lambda: self._step(scan, seq, pts, times)

    def _step(self, scan: Scan, seq: int, pts: FloatArray, times: FloatArray) -> OdometryStep:
        assert self.runner is not None  # handed back by close()
        front = self.runner.result(seq)
        self.consumed = seq
        v = self.velocity_hint if self.velocity_hint is not None else front.velocity
        t_max = float(times.max()) if len(times) else 0.0
        motion = self._imu_motion(scan.stamp, scan.stamp + t_max)
        if motion is not None:
            lidar_body = pts @ self.T_imu_lidar[:3, :3].T + self.T_imu_lidar[:3, 3]
            body = motion.deskew(lidar_body, times, scan.stamp)
        elif self.cfg.deskew:
            body = deskew(pts, times, scan.stamp, self.T_imu_lidar, v, front.omega, self.imu)
        else:
            body = pts @ self.T_imu_lidar[:3, :3].T + self.T_imu_lidar[:3, 3]
        return OdometryStep(scan.stamp, front.T, body, seq)

    def map_share(
        self, step: OdometryStep, voxel: float, max_points: int
    ) -> np.ndarray | PendingCloud:
        """The step's share of the assembled map (``frame_clouds.map_share``), from the
        front end's process when it has one (then pending: it mostly waits, the back end
        does not)."""
        assert self.runner is not None  # handed back by close()
        return self.runner.map_share(step.seq, step.points, voxel, max_points)


class ExternalOdometry:
    """Odometry recorded in the bag: nav_msgs/Odometry poses + a registered cloud topic.

    The cloud is taken as already deskewed and in the body frame at its stamp (FAST-LIO's
    ``/cloud_registered_body``); each cloud is paired with the odometry message closest in time.
    """

    def __init__(
        self,
        reader: SequenceReader,
        cfg: OdometryConfig,
        min_range: float = 0.0,
        max_range: float = np.inf,
        max_gap: float = 0.05,
    ) -> None:
        from paloc.errors import ConfigError

        if not cfg.odom_topic or not cfg.cloud_topic:
            raise ConfigError(
                "odometry.odom_topic", "external odometry needs odom_topic and cloud_topic"
            )
        stamps, poses = [], []
        for stamp, msg in reader.messages(cfg.odom_topic):
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            stamps.append(stamp)
            poses.append(pose_from_quaternion([q.x, q.y, q.z, q.w], (p.x, p.y, p.z)))
        if not stamps:
            raise ConfigError("odometry.odom_topic", f"no messages on {cfg.odom_topic}")
        self.stamps = np.asarray(stamps)
        self.poses = np.asarray(poses)
        self.reader = reader
        self.cfg = cfg
        self.min_range, self.max_range = min_range, max_range
        self.max_gap = max_gap

    def reset(self) -> None:
        """Recorded odometry cannot be restarted; its steps stay in one frame."""

    def set_velocity(self, v_body: FloatArray | None) -> None:
        """The recorded odometry is final; nothing to feed back."""

    def set_imu_state(self, *state: float | FloatArray) -> None:
        """The recorded clouds are already deskewed."""

    def map_share(self, step: OdometryStep, voxel: float, max_points: int) -> np.ndarray:
        from paloc.engine.frame_clouds import map_share

        return map_share(step.points, voxel, max_points)

    def frames(
        self,
        reader: SequenceReader | None = None,
        start: float | None = None,
        stop: float | None = None,
    ) -> Iterator[FrameItem]:
        """(cloud, points in range, step) for each registered cloud with an odometry message
        within max_gap."""
        for scan in self.reader.scans(self.cfg.cloud_topic, start, stop):
            i = int(np.argmin(np.abs(self.stamps - scan.stamp)))
            if abs(self.stamps[i] - scan.stamp) > self.max_gap:
                continue
            step = OdometryStep(scan.stamp, self.poses[i], np.asarray(scan.points, np.float64))
            valid = valid_points(scan.points, self.min_range, self.max_range)
            yield scan, valid, _given(step)


def _given(step: OdometryStep) -> Callable[[], OdometryStep]:
    """A step already computed, as the call that gives it."""
    return lambda: step
