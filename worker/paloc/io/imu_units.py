"""Which unit an IMU reports acceleration in: m/s^2 (REP 145) or g (Livox Mid-360/Avia, some
MEMS drivers), told from the norm of the specific force while the sensor is still.

Still, the accelerometer measures gravity only: 9.81 in m/s^2, 1.0 in g. Samples whose gyro
rate is small are taken as still; the median norm of those (of all samples when too few are
still, e.g. a bag that starts moving: the mean specific force of a ground or handheld platform
is still about gravity) decides. Norms far from both are reported and left as they are.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

G = 9.80665  # m/s^2 per g (standard gravity)
STILL_GYRO = 0.05  # rad/s: below this a sample counts as still
MIN_STILL = 50


@dataclass(frozen=True)
class AccUnit:
    unit: str  # "m/s^2", "g" or "unknown"
    scale: float  # factor applied to reach m/s^2
    norm: float  # median |acc| of the samples used, in the reported unit
    samples: int
    still: bool  # True if those samples were still ones
    source: str  # "detected" or "config"

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def label(self) -> str:
        which = "still samples" if self.still else "all samples"
        how = f"median |acc| {self.norm:.3f} over {self.samples} {which}"
        if self.source == "config":
            return f"{self.unit} (config; {how})"
        if self.unit == "g":
            return f"g, converted to m/s^2 (detected: {how})"
        if self.unit == "unknown":
            return f"unknown ({how}: neither ~1 g nor ~9.81 m/s^2), used as m/s^2"
        return f"m/s^2 (detected: {how})"


def detect_acc_unit(acc: np.ndarray, gyr: np.ndarray, given: str = "auto") -> AccUnit:
    """The unit of ``acc`` (M, 3); ``given`` ("g", "m/s^2") overrides the detection."""
    norms = np.linalg.norm(acc, axis=1) if len(acc) else np.zeros(0)
    still = np.linalg.norm(gyr, axis=1) < STILL_GYRO if len(gyr) else np.zeros(0, bool)
    use_still = int(still.sum()) >= MIN_STILL
    sample = norms[still] if use_still else norms
    norm = float(np.median(sample)) if sample.size else float("nan")
    n = int(sample.size)
    if given != "auto":
        return AccUnit(given, G if given == "g" else 1.0, norm, n, use_still, "config")
    if 0.7 < norm < 1.3:
        return AccUnit("g", G, norm, n, use_still, "detected")
    if 7.0 < norm < 13.0:
        return AccUnit("m/s^2", 1.0, norm, n, use_still, "detected")
    return AccUnit("unknown", 1.0, norm, n, use_still, "detected")
