"""IMU samples the engine does not trust: saturated axes and impact spikes.

Real IMUs clip at their range (+-2..16 g, +-250..2000 deg/s) and report impacts (a foot
strike, a bump) as one or two samples of hundreds of m/s^2. Integrated as they are, one
sample of 300 m/s^2 at 400 Hz changes the velocity by 0.75 m/s. Per axis of every sample:

- *saturated*: at the stream's own clip level (the axis's largest or smallest value, among
  the samples that are not spikes, held by at least two consecutive samples, and longer than
  any other value of the axis is repeated, and further than the spread floor below from the
  axis's median; when no axis of the sensor goes beyond
  it, it is the sensor's range, on every axis and of either sign), or at or beyond
  ``imu.acc_range`` / ``gyr_range`` when given;
- *spike*: further from the running median of ``spike_window`` samples than ``spike_k``
  times the local spread (1.4826 times the median of the absolute deviations from it over
  four windows and one sample, floored at ``spike_floor_acc`` / ``spike_floor_gyr`` so that
  a still IMU's tiny spread does not make its noise a spike). A median over 9 samples keeps
  its level through one to four bad samples, and follows a gait, a turn or a step in the
  rate; the spread over 37: over 9 samples it is so unsteady that 0.2 % of white noise
  samples were 10 of its spreads off (3e-6 over 37, none of a 5 m/s^2 vibration).

A spiking axis is replaced by the local robust level (the running median at the nearest
samples that do not spike, interpolated in time) before anything integrates it. A saturated
axis that does not spike keeps its value: the truth is at the clip level or beyond it, so the
clip level is the nearest value to it there is (a clipped vibration's median lies well inside
it), and a spike at the rail is replaced as a spike. Every flagged sample is kept
(``ImuOutliers``), so that the IMU factor of a frame interval with flagged samples is
down-weighted and the stillness test leaves them out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import median_filter

from paloc.core.arrays import BoolArray, FloatArray, IntArray
from paloc.engine.config import ImuConfig
from paloc.io.types import ImuData

MAD_SIGMA = 1.4826  # a normal distribution's sigma per median absolute deviation
RANGE_SHARE = 0.995  # a value within 0.5 % of the given range is at it (int16 steps, scaling)
SATURATION_RUN = 2  # consecutive samples at the extreme that make it a clip level
SPREAD_WINDOWS = 4  # the spread's median runs over this many level windows (and one sample)


@dataclass
class ImuOutliers:
    """Which axes of which samples were flagged, (M, 3) each, per sensor and kind (an axis can
    be both: a spike at the rail); and per sample (M,), computed once: ``acc`` / ``gyr`` (the
    sensor's value is flagged on some axis), ``flagged`` (either), ``saturated`` (some axis
    of either), ``acc_clipped`` (a saturated specific force kept as it is: not a spike)."""

    acc_saturated: BoolArray
    gyr_saturated: BoolArray
    acc_spike: BoolArray
    gyr_spike: BoolArray
    acc: BoolArray = field(init=False)
    gyr: BoolArray = field(init=False)
    flagged: BoolArray = field(init=False)
    saturated: BoolArray = field(init=False)
    acc_clipped: BoolArray = field(init=False)

    def __post_init__(self) -> None:
        self.acc = _any_axis(self.acc_saturated | self.acc_spike)
        self.gyr = _any_axis(self.gyr_saturated | self.gyr_spike)
        self.flagged = self.acc | self.gyr
        self.saturated = _any_axis(self.acc_saturated) | _any_axis(self.gyr_saturated)
        self.acc_clipped = _any_axis(self.acc_saturated & ~self.acc_spike)

    def summary(self) -> dict[str, int]:
        """Samples with a saturated axis, samples with a spike (and none saturated)."""
        spike = (self.acc_spike.any(axis=1) | self.gyr_spike.any(axis=1)) & ~self.saturated
        return {"saturated": int(self.saturated.sum()), "spikes": int(spike.sum())}


def _any_axis(flags: BoolArray) -> BoolArray:
    """(M,): whether any axis of each sample of ``flags`` (M, C) is flagged."""
    # numpy's stub types any(axis=1) as np.bool | array (it does not know the shape)
    per_sample: BoolArray = flags.any(axis=1)  # type: ignore[assignment]
    return per_sample


def running_level(x: FloatArray, window: int) -> tuple[FloatArray, FloatArray]:
    """Running median of each column of ``x`` (M, C) over ``window`` samples, and the robust
    spread around it (sigma from the running median of the absolute deviations, over
    ``SPREAD_WINDOWS`` windows and one sample); mirrored at both ends."""
    level = median_filter(x, size=(window, 1), mode="mirror")
    wide = SPREAD_WINDOWS * window + 1
    mad = median_filter(np.abs(x - level), size=(wide, 1), mode="mirror")
    return level, MAD_SIGMA * mad


def spikes(x: FloatArray, window: int, k: float, floor: float) -> BoolArray:
    """(M, C) samples further from their running median than k times the floored spread."""
    if len(x) < SPREAD_WINDOWS * window + 1:
        return np.zeros(x.shape, bool)
    level, spread = running_level(x, window)
    far: BoolArray = np.abs(x - level) > k * np.maximum(spread, floor)
    return far


def _runs(mask: BoolArray) -> tuple[IntArray, IntArray]:
    """Starts and ends (exclusive) of the runs where ``mask`` holds."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return edges[0::2], edges[1::2]


def _in_runs(mask: BoolArray, run: int) -> BoolArray:
    """(M,) True where ``mask`` holds for ``run`` or more consecutive samples."""
    starts, ends = _runs(mask)
    out = np.zeros(len(mask), bool)
    long = ends - starts >= run
    for s, e in zip(starts[long], ends[long], strict=True):
        out[s:e] = True
    return out


def _longest_repeat(col: FloatArray, mask: BoolArray) -> int:
    """Most consecutive samples of ``col`` with one value, among those in ``mask``: 1 for a
    live stream, 2 where a driver publishes every reading twice, more in coarse steps."""
    same = (col[1:] == col[:-1]) & mask[1:] & mask[:-1]
    if not same.any():
        return 1
    starts, ends = _runs(same)
    return int((ends - starts).max()) + 1


def saturated(x: FloatArray, spike: BoolArray, limit: float | None, margin: float) -> BoolArray:
    """(M, C) samples of one sensor at its clip level: at or beyond ``limit`` when given; and
    at an axis's own extreme (over the samples that do not ``spike``) where two consecutive
    samples hold it (and more than any other value of the axis is repeated: a driver that
    publishes every reading twice repeats the largest one too) and it lies more than
    ``margin`` from the axis's median (a still axis in coarse steps repeats its largest
    value too). An extreme that no other axis exceeds is the
    sensor's range: every axis at it, of either sign, is saturated (a vibration that clips
    at +2 g on every other sample may reach -2 g on single samples only)."""
    out = np.zeros(x.shape, bool)
    if limit is not None:
        out |= np.abs(x) >= RANGE_SHARE * limit
    keep = ~spike
    if keep.sum() < SATURATION_RUN:
        return out
    top = float(np.abs(x[keep]).max())
    for c in range(x.shape[1]):
        col, ok = x[:, c], keep[:, c]
        if ok.sum() < SATURATION_RUN:
            continue
        middle = float(np.median(col[ok]))
        top_c, bottom_c = col[ok].max(), col[ok].min()
        # a clip level is held longer than any other value of the axis is repeated
        run = max(SATURATION_RUN, _longest_repeat(col, ok & (col < top_c) & (col > bottom_c)) + 1)
        for extreme in (top_c, bottom_c):
            if abs(extreme - middle) <= margin:
                continue
            at = (col == extreme) & ok
            if not _in_runs(at, run).any():
                continue
            if abs(extreme) >= top:  # nothing but spikes beyond it: the sensor's range
                out |= (np.abs(x) >= abs(extreme)) & keep
            else:
                out[:, c] |= at
    return out


def replace(t: FloatArray, x: FloatArray, flags: BoolArray, window: int) -> FloatArray:
    """``x`` with each flagged value replaced by the running median (over ``window``) at the
    nearest unflagged samples of its axis, interpolated in time (held beyond the ends)."""
    if not flags.any():
        return x
    level = median_filter(x, size=(window, 1), mode="mirror") if len(x) >= window else x
    out = x.copy()
    for c in range(x.shape[1]):
        bad = flags[:, c]
        if not bad.any():
            continue
        good = ~bad
        if not good.any():  # nothing to go by on this axis: its median level
            out[bad, c] = float(np.median(x[:, c]))
            continue
        out[bad, c] = np.interp(t[bad], t[good], level[good, c])
    return out


def detect(imu: ImuData, cfg: ImuConfig) -> ImuOutliers:
    """The saturated and spiking axes of every sample (rules in the module docstring)."""
    w, k = cfg.spike_window, cfg.spike_k
    acc_spike = spikes(imu.acc, w, k, cfg.spike_floor_acc)
    gyr_spike = spikes(imu.gyr, w, k, cfg.spike_floor_gyr)
    acc_sat = saturated(imu.acc, acc_spike, cfg.acc_range, cfg.spike_floor_acc)
    gyr_sat = saturated(imu.gyr, gyr_spike, cfg.gyr_range, cfg.spike_floor_gyr)
    return ImuOutliers(acc_sat, gyr_sat, acc_spike, gyr_spike)


def clean(imu: ImuData, cfg: ImuConfig) -> tuple[ImuData, ImuOutliers]:
    """The stream with its spiking axes replaced by the local robust level, and the flags."""
    found = detect(imu, cfg)
    w = cfg.spike_window
    acc = replace(imu.t, imu.acc, found.acc_spike, w)
    gyr = replace(imu.t, imu.gyr, found.gyr_spike, w)
    return ImuData(imu.t, acc, gyr), found
