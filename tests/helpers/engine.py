"""Faults for the engine: a burst of scans from a displaced pose, a solver that fails on cue,
impact spikes and clipping in the IMU."""

from __future__ import annotations

import shutil

import gtsam
import numpy as np
from scipy.spatial.transform import Rotation

from paloc.io.bag_reader import SequenceReader
from paloc.io.bag_writer import BagWriter

BURST = (40, 50)  # frames replaced by scans from a displaced pose (4-5 s, walking)


def burst_bag(seq, dst, frames, shift=(1.5, 0.8, 0.0), yaw_deg=25.0):
    """The bag with the scans of ``frames`` moved rigidly, as if the sensor were elsewhere
    (1.7 m, 25 deg away): the scans still fit the map, at the wrong place."""
    return fault_bag(seq, dst, bursts=[tuple(frames)], shift=shift, yaw_deg=yaw_deg)


def imu_faults(t, acc, spikes=20, clip=(4.0, 5.0), clip_g=2.0, seed=0, quiet=0.6):
    """``acc`` (M, 3) with faults of a real IMU: ``spikes`` impacts of 150-450 m/s^2 (either
    sign) on one or two samples of a random axis, none within ``quiet`` s of the start (the
    start's gravity); and over ``clip`` (s from the start) a vibration of up to 30 m/s^2 at
    87 Hz on every axis, faded in and out over 0.1 s, that the accelerometer clips at
    +-``clip_g`` g (the motion the vibration adds is 0.1 mm, its velocity 5 cm/s with no drift:
    the truth still holds). Also the spikes' first samples."""
    rng = np.random.default_rng(seed)
    t = np.asarray(t, float) - t[0]
    out = np.array(acc, float)
    inside = np.flatnonzero((t >= quiet) & (t < t[-1] - 0.1))
    first = np.sort(rng.choice(inside, spikes, replace=False))
    for i in first:
        axis, size = rng.integers(3), rng.uniform(150.0, 450.0) * rng.choice([-1.0, 1.0])
        out[i : i + rng.integers(1, 3), axis] += size
    if clip is not None:
        burst = (t >= clip[0]) & (t < clip[1])
        phase = rng.uniform(0, 2 * np.pi, 3)
        tb = t[burst]
        fade = np.minimum(np.minimum(tb - clip[0], clip[1] - tb) / 0.1, 1.0)
        fade = 0.5 - 0.5 * np.cos(np.pi * fade)
        out[burst] += 30.0 * fade[:, None] * np.sin(2 * np.pi * 87.0 * tb[:, None] + phase)
        limit = clip_g * 9.81
        out[burst] = np.clip(out[burst], -limit, limit)
    return out, first


def imu_fault_bag(seq, dst, **faults):
    """The bag with ``imu_faults`` in its accelerometer; the scans as they were."""
    return fault_bag(seq, dst, imu=faults)


def fault_bag(seq, dst, bursts=(), imu=None, shift=(1.5, 0.8, 0.0), yaw_deg=25.0):
    """The bag with the scans of each (first, end) of ``bursts`` moved rigidly by ``shift``
    and ``yaw_deg`` (they fit the map at the wrong place: tracking is lost there), and, with
    ``imu`` (``imu_faults``' arguments), faults in its accelerometer."""
    dtype = np.dtype([("x", "f4"), ("y", "f4"), ("z", "f4"), ("time", "f4")])
    R = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    dst.mkdir(parents=True, exist_ok=True)
    with SequenceReader(seq / "sequence.bag") as reader, BagWriter(dst / "sequence.bag") as w:
        samples = reader.imu()
        acc = samples.acc if imu is None else imu_faults(samples.t, samples.acc, **imu)[0]
        w.write_imu_batch("/imu", np.round(samples.t * 1e9), "imu", acc, samples.gyr)
        for i, scan in enumerate(reader.scans()):
            pts = np.asarray(scan.points, float)
            if any(first <= i < end for first, end in bursts):
                pts = pts @ R.T + np.asarray(shift)
            cloud = np.zeros(len(pts), dtype)
            cloud["x"], cloud["y"], cloud["z"] = pts.T
            cloud["time"] = scan.times
            w.write_pointcloud2("/points", int(round(scan.stamp * 1e9)), "lidar", cloud)
    shutil.copy(seq / "metadata.json", dst / "metadata.json")
    return dst / "sequence.bag"


class _WrappedSmoother:
    """The engine's real online solver (gtsam's ISAM2-based fixed-lag smoother) behind the
    subclass's ``update``: everything else goes to it."""

    real = gtsam.IncrementalFixedLagSmoother

    def __init__(self, *args):
        self._isam = self.real(*args)

    def __getattr__(self, name):
        return getattr(self._isam, name)


class FlakySmoother(_WrappedSmoother):
    """A solver whose updates fail from the ``fail_from``-th on (``times`` of them), as gtsam
    fails on an indeterminate system."""

    calls = 0
    fail_from = 30
    times = 1

    def update(self, *args):
        cls = type(self)
        cls.calls += 1
        if cls.fail_from <= cls.calls < cls.fail_from + cls.times:
            raise RuntimeError(
                "\nIndeterminate linear system detected while working near variable\n"
                f"8502796096475496448 (Symbol: v{cls.calls - 1})."
            )
        return self._isam.update(*args)


class FailingSmoother(_WrappedSmoother):
    """A solver whose updates fail, as gtsam fails on an indeterminate system, whenever
    ``fails(factor_keys, value_keys)`` says so (``factor_keys``: the key set of each factor
    of the update, ``value_keys``: the keys of its new values); ``failures`` counts them."""

    failures = 0
    symbol = "v60"

    @staticmethod
    def fails(factor_keys: list[set[int]], value_keys: set[int]) -> bool:
        return False

    def update(self, *args):
        cls = type(self)
        if len(args) >= 2:
            graph, values = args[0], args[1]
            keys = [set(graph.at(i).keys()) for i in range(graph.size()) if graph.at(i)]
            if cls.fails(keys, set(values.keys())):
                cls.failures += 1
                raise RuntimeError(
                    "Indeterminant linear system detected while working near variable "
                    f"7782220156096217148 (Symbol: {cls.symbol})."
                )
        return self._isam.update(*args)


def frames_fail(frames: range):
    """``FailingSmoother.fails`` for: every update that holds a state of ``frames`` fails (the
    solver cannot solve those frames, however it is tried)."""
    from gtsam.symbol_shorthand import V, X

    bad = {X(k) for k in frames} | {V(k) for k in frames}

    def fails(factor_keys: list[set[int]], value_keys: set[int]) -> bool:
        return bool(value_keys & bad) or any(keys & bad for keys in factor_keys)

    return fails


def link_fails(frame: int):
    """``FailingSmoother.fails`` for: every update that holds a factor linking ``frame`` - 1 to
    ``frame`` fails (stabilising and solving the whole graph again cannot help; a graph
    without that link solves)."""
    from gtsam.symbol_shorthand import V, X

    before, after = {X(frame - 1), V(frame - 1)}, {X(frame), V(frame)}

    def fails(factor_keys: list[set[int]], value_keys: set[int]) -> bool:
        return any(keys & before and keys & after for keys in factor_keys)

    return fails
