"""A timed 6-DoF trajectory: the one pose container that evaluation, I/O and the engine share.

Positions and quaternions are stored as flat arrays (not 4x4 matrices) because metrics and
writers are vectorised over them; quaternions are xyzw (scipy and TUM order), normalised on
construction. Timestamps must be finite and non-decreasing, so association can use
``searchsorted`` and a bad file fails here, with a message, instead of producing wrong numbers.
A repeated stamp is kept, as evo keeps it: real ground-truth files (TUM RGB-D, EuRoC) have
them, and dropping one would change which poses are paired and so the numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from paloc.core.arrays import BoolArray, FloatArray, IntArray
from paloc.core.geometry import (
    left_product_matrix,
    matrices_from_quaternions,
    quaternion_from_matrix,
)
from paloc.errors import PalocError

if TYPE_CHECKING:  # scipy is imported where a Rotation is built (see paloc.core.geometry)
    from scipy.spatial.transform import Rotation


class TrajectoryError(PalocError):
    """A trajectory is malformed (shape, NaN, unsorted time); the message names what and where."""

    def __init__(self, problem: str, source: str | None = None):
        self.problem = problem
        self.source = source
        super().__init__(f"{source}: {problem}" if source else problem)


@dataclass
class Trajectory:
    timestamps: FloatArray  # (N,) seconds, non-decreasing
    positions: FloatArray  # (N, 3) metres
    quaternions: FloatArray  # (N, 4) xyzw, unit norm
    source: str | None = field(default=None, compare=False)  # file/topic, used in messages

    def __post_init__(self) -> None:
        self.timestamps = np.ascontiguousarray(self.timestamps, dtype=np.float64).reshape(-1)
        self.positions = np.ascontiguousarray(self.positions, dtype=np.float64)
        self.quaternions = np.ascontiguousarray(self.quaternions, dtype=np.float64)
        self._validate()

    def _validate(self) -> None:
        n = self.timestamps.shape[0]
        if self.positions.shape != (n, 3):
            raise TrajectoryError(
                f"positions have shape {self.positions.shape}, expected ({n}, 3)", self.source
            )
        if self.quaternions.shape != (n, 4):
            raise TrajectoryError(
                f"quaternions have shape {self.quaternions.shape}, expected ({n}, 4)", self.source
            )
        for name, arr in (
            ("timestamps", self.timestamps),
            ("positions", self.positions),
            ("quaternions", self.quaternions),
        ):
            bad = ~np.isfinite(arr.reshape(n, -1)).all(axis=1) if n else np.zeros(0, bool)
            if bad.any():
                i = int(np.argmax(bad))
                raise TrajectoryError(
                    f"{int(bad.sum())} of {n} poses have non-finite {name} (first at pose {i})",
                    self.source,
                )
        norms = np.linalg.norm(self.quaternions, axis=1)
        if n and (norms < 1e-6).any():
            i = int(np.argmax(norms < 1e-6))
            raise TrajectoryError(f"pose {i} has a zero quaternion", self.source)
        if n:
            self.quaternions = self.quaternions / norms[:, None]
        if n > 1:
            back = self.timestamps[1:] < self.timestamps[:-1]
            if back.any():
                i = int(np.argmax(back))
                raise TrajectoryError(
                    f"timestamps must not decrease: pose {i + 1} at "
                    f"{self.timestamps[i + 1]:.9f} s comes after {self.timestamps[i]:.9f} s "
                    f"({int(back.sum())} such steps)",
                    self.source,
                )

    def __len__(self) -> int:
        return int(self.timestamps.shape[0])

    @property
    def repeated_stamps(self) -> int:
        """Poses whose stamp equals the previous pose's (kept, and reported)."""
        return int(np.count_nonzero(self.timestamps[1:] == self.timestamps[:-1]))

    @classmethod
    def from_matrices(
        cls, timestamps: FloatArray, T: ArrayLike, source: str | None = None
    ) -> Trajectory:
        """Build from (N, 4, 4) homogeneous poses (world <- body)."""
        T = np.asarray(T, dtype=np.float64)
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise TrajectoryError(f"pose matrices have shape {T.shape}, expected (N, 4, 4)", source)
        if len(T) == 0:
            return cls(np.asarray(timestamps, float), np.zeros((0, 3)), np.zeros((0, 4)), source)
        if not np.isfinite(T).all():
            raise TrajectoryError("pose matrices contain non-finite values", source)
        from scipy.spatial.transform import Rotation

        quats = Rotation.from_matrix(T[:, :3, :3]).as_quat()
        return cls(timestamps, T[:, :3, 3].copy(), quats, source)

    @classmethod
    def from_rotations(
        cls,
        timestamps: FloatArray,
        positions: FloatArray,
        rotations: Rotation,
        source: str | None = None,
    ) -> Trajectory:
        return cls(timestamps, positions, rotations.as_quat().reshape(-1, 4), source)

    @property
    def rotations(self) -> Rotation:
        from scipy.spatial.transform import Rotation

        return Rotation.from_quat(self.quaternions)

    def rotation_matrices(self) -> FloatArray:
        """(N, 3, 3), read-only; kept until ``quaternions`` is replaced, because APE, every RPE
        delta and every KITTI length ask for them again."""
        cached: tuple[FloatArray, FloatArray] | None = self.__dict__.get("_rotation_cache")
        if cached is not None and cached[0] is self.quaternions:
            return cached[1]
        R = matrices_from_quaternions(self.quaternions)
        self._cache_rotations(R)
        return R

    def _cache_rotations(self, R: FloatArray) -> None:
        R.setflags(write=False)
        self.__dict__["_rotation_cache"] = (self.quaternions, R)

    def matrices(self) -> FloatArray:
        """(N, 4, 4) homogeneous poses."""
        T = np.zeros((len(self), 4, 4))
        T[:, :3, :3] = self.rotation_matrices()
        T[:, :3, 3] = self.positions
        T[:, 3, 3] = 1.0
        return T

    @property
    def quaternions_wxyz(self) -> FloatArray:
        return self.quaternions[:, [3, 0, 1, 2]]

    @property
    def duration(self) -> float:
        return float(self.timestamps[-1] - self.timestamps[0]) if len(self) else 0.0

    @property
    def path_length(self) -> float:
        return float(np.linalg.norm(np.diff(self.positions, axis=0), axis=1).sum())

    def _with(
        self,
        timestamps: FloatArray | None = None,
        positions: FloatArray | None = None,
        quaternions: FloatArray | None = None,
    ) -> Trajectory:
        """A copy with some arrays replaced, skipping validation (inputs derive from valid data)."""
        out = object.__new__(Trajectory)
        out.timestamps = self.timestamps if timestamps is None else timestamps
        out.positions = self.positions if positions is None else positions
        out.quaternions = self.quaternions if quaternions is None else quaternions
        out.source = self.source
        return out

    def subset(self, index: IntArray | BoolArray) -> Trajectory:
        """Poses at ``index`` (int array or mask).

        Association may pick one pose twice (as evo does), so the result may repeat a stamp;
        that is why this does not re-validate.
        """
        return self._with(self.timestamps[index], self.positions[index], self.quaternions[index])

    def shifted(self, offset: float) -> Trajectory:
        """The same poses with ``offset`` seconds added to every timestamp."""
        return self._with(timestamps=self.timestamps + offset)

    def transformed(self, T: ArrayLike, scale: float = 1.0) -> Trajectory:
        """Left-multiply every pose by the similarity (s, R, t): p' = s R p + t, R' = R R_i.

        The quaternions are multiplied by R's quaternion as one (4, 4) matrix product, and the
        rotation matrices by R, so no conversion runs per pose.
        """
        T = np.asarray(T, dtype=np.float64)
        R, t = T[:3, :3], T[:3, 3]
        pos = (scale * self.positions) @ R.T + t
        if len(self) == 0:
            return self._with(positions=pos)
        left = left_product_matrix(quaternion_from_matrix(R))
        out = self._with(positions=pos, quaternions=self.quaternions @ left.T)
        out._cache_rotations(np.matmul(R, self.rotation_matrices()))
        return out

    def interpolate(self, times: ArrayLike) -> Trajectory:
        """Poses at ``times``: positions linear, orientations slerp (shortest arc) between the
        neighbouring poses; times outside the span are clamped to the first/last pose.

        Between two poses with the same stamp (only at the ends, where ``times`` is clamped)
        the earlier one is taken, as evo does.
        """
        if len(self) < 2:
            raise TrajectoryError("interpolation needs at least 2 poses", self.source)
        from scipy.spatial.transform import Rotation

        times = np.asarray(times, dtype=np.float64).reshape(-1)
        idx = np.clip(np.searchsorted(self.timestamps, times, side="left"), 1, len(self) - 1)
        t0, t1 = self.timestamps[idx - 1], self.timestamps[idx]
        dt = t1 - t0
        frac = np.clip(np.where(dt > 0, (times - t0) / np.where(dt > 0, dt, 1.0), 0.0), 0.0, 1.0)
        p0, p1 = self.positions[idx - 1], self.positions[idx]
        pos = p0 + frac[:, None] * (p1 - p0)
        r0, r1 = (
            Rotation.from_quat(self.quaternions[idx - 1]),
            Rotation.from_quat(self.quaternions[idx]),
        )
        rot = r0 * Rotation.from_rotvec(frac[:, None] * (r0.inv() * r1).as_rotvec())
        return self._with(times, pos, rot.as_quat().reshape(-1, 4))

    def span_text(self) -> str:
        """'[a, b] s (N poses)' for error messages."""
        if len(self) == 0:
            return "no poses"
        return f"[{self.timestamps[0]:.6f}, {self.timestamps[-1]:.6f}] s ({len(self)} poses)"
