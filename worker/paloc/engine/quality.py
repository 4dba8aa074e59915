"""The quality verdict: what a run can certify, frame by frame and as a whole.

Every frame ends up ``certified``, ``bridged`` or ``lost``, with the reason:

- certified: a trusted map registration held the frame (or it lies in a gap of at most
  ``quality.max_gap`` between two such frames), the scan placed at the frame's *final* pose
  still fits the map nearly as well as at its registered pose, the final pose is within
  ``max_correction`` of the registered one along the directions the registration measures,
  and the marginal position sigma is at most ``max_sigma`` (along the directions the scan does
  not measure the IMU and the odometry hold the pose, and their uncertainty grows with time);
- bridged: no trusted registration (the map factor was skipped or rejected, or the position
  uncertainty grew beyond the bound): odometry and IMU carried the pose between frames that
  were held; or the frame is near a numerical failure of the solver, which the graph crossed
  by starting a new segment;
- lost: the run did not know where it was: the front end failed, the gap outlasted
  ``tracking.lost_after`` and ended away from the bridge (or not at all), a search found the
  run elsewhere than the bridge said, or the final pose left the scan's registration.

The run's verdict: pass (certified coverage >= ``pass_coverage`` and no uncertified gap
longer than ``pass_max_gap``), degraded (coverage >= ``degraded_coverage``, or a start that
no later scan confirmed against another place that fitted as well), fail otherwise or when
the run ended early.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from paloc.core.arrays import BoolArray, FloatArray
from paloc.engine.config import EngineConfig
from paloc.engine.prior_map import PriorMap

CERTIFIED, BRIDGED, LOST = "certified", "bridged", "lost"
VERDICTS = ("pass", "degraded", "fail")


@dataclass
class FitCheck:
    """The scan at a frame's final pose against the map, and against its registration."""

    fitness: float  # share of check points within the gate of the map (PriorMap.fit)
    offset_trans: float  # m: final pose - registered pose, along the measured directions
    offset_rot: float  # rad


def scan_fit(prior: PriorMap, points: np.ndarray, T: FloatArray, gate: float) -> float:
    """Fitness of body points at pose T (``PriorMap.fit``: the share within ``gate`` of
    the map), the measure the registration was trusted by."""
    pts = np.asarray(points, np.float64)
    return prior.fit(pts @ T[:3, :3].T + T[:3, 3], gate)


def measured_offset(
    registered: FloatArray, observed: FloatArray | None, T: FloatArray, char_length: float
) -> tuple[float, float]:
    """How far pose T is from the registered pose along the directions the registration
    measures: ``observed`` (6, d) orthonormal in the scaled tangent (rotation times
    ``char_length``, so both blocks are metres). Returns (m, rad)."""
    from paloc.engine.trust import tangent

    if observed is None or observed.size == 0:
        return 0.0, 0.0
    scale = np.array([char_length] * 3 + [1.0] * 3)
    xi = tangent(registered, T) * scale
    along = (observed @ (observed.T @ xi)) / scale
    return float(np.linalg.norm(along[3:])), float(np.linalg.norm(along[:3]))


def observed_directions(information: FloatArray, char_length: float, sigma: float) -> FloatArray:
    """(6, d) orthonormal scaled directions that ``information`` pins to within ``sigma`` (m;
    rotation times ``char_length``)."""
    scale = np.array([char_length] * 3 + [1.0] * 3)
    lam, U = np.linalg.eigh(information / np.outer(scale, scale))
    return U[:, lam >= 1.0 / sigma**2]


@dataclass
class FrameTrust:
    """What the tracking knew of one frame."""

    stamp: float
    trusted: bool  # a trusted map registration entered the graph at this frame
    state: str  # trust.TRACKING / BRIDGING / LOST
    reason: str  # why the registration was not trusted (empty when it was)
    failure: str  # trust.Assessment.failure: what failed (empty when trusted)
    check_points: np.ndarray  # (n, 3) float32 body points for the final check
    online_fit: float  # FitCheck.fitness at the registered pose (NaN when not trusted)
    registered: FloatArray | None = None  # 4x4 the trusted registration's measured pose
    observed: FloatArray | None = None  # (6, d) the tangent directions it measures
    solver: str = ""  # the solver failure near this frame (empty when there was none)


@dataclass
class Quality:
    status: list[str]  # per frame
    reasons: list[str]
    checks: list[FitCheck]
    sigma: FloatArray  # (N,) largest marginal position sigma, m
    summary: dict[str, Any]  # run.json["quality"]


def _runs(values: list[str] | list[bool]) -> list[tuple[int, int]]:
    """[i0, i1) index ranges of equal consecutive values."""
    out: list[tuple[int, int]] = []
    i0 = 0
    for i in range(1, len(values) + 1):
        if i == len(values) or values[i] != values[i0]:
            out.append((i0, i))
            i0 = i
    return out


def certify(
    prior: PriorMap,
    frames: list[FrameTrust],
    poses: FloatArray,
    covariances: FloatArray,
    cfg: EngineConfig,
    ended_early: str | None = None,
    doubt: str | None = None,
) -> Quality:
    """Per-frame status and reason, and the run's summary (see the module docstring).
    ``doubt``: a reason no frame can remove (an unconfirmed start): at best degraded."""
    qc, mc = cfg.quality, cfg.map_factor
    stamps = np.array([f.stamp for f in frames])
    held = _held(frames, stamps, qc.max_gap)
    sigma = position_sigma(covariances)
    status, reasons, checks = [], [], []
    for k, f in enumerate(frames):
        fitness = scan_fit(prior, f.check_points, poses[k], qc.check_gate)
        off = (
            measured_offset(f.registered, f.observed, poses[k], mc.char_length)
            if f.registered is not None
            else (float("nan"), float("nan"))
        )
        c = FitCheck(fitness, *off)
        checks.append(c)
        if f.state == "lost":
            status.append(LOST)
            reasons.append(f"lost: {f.reason}")
            continue
        if f.solver:
            status.append(BRIDGED)
            reasons.append(f.solver)
            continue
        if not held[k]:
            status.append(BRIDGED)
            reasons.append(f"no trusted map registration ({f.reason})")
            continue
        reference = f.online_fit if np.isfinite(f.online_fit) else None
        if reference is not None and c.fitness < reference - qc.fit_drop:
            status.append(LOST)
            reasons.append(
                f"the final pose does not fit the scan (fitness {c.fitness:.2f}, "
                f"{reference:.2f} when registered)"
            )
            continue
        if c.offset_trans > qc.max_offset_trans or c.offset_rot > qc.max_offset_rot:
            # the map and the motion disagree: not certified; far apart, the run was lost
            far = c.offset_trans > qc.lost_offset_trans or c.offset_rot > qc.lost_offset_rot
            status.append(LOST if far else BRIDGED)
            reasons.append(
                f"the final pose is {c.offset_trans * 100:.1f} cm / "
                f"{np.rad2deg(c.offset_rot):.2f} deg off its registration"
            )
            continue
        if not np.isfinite(sigma[k]):
            status.append(BRIDGED)
            reasons.append("position uncertainty unknown (no marginal covariance)")
            continue
        if sigma[k] > qc.max_sigma:
            status.append(BRIDGED)
            bound = f"sigma {sigma[k] * 100:.1f} cm > {qc.max_sigma * 100:.1f}"
            if np.isfinite(c.offset_trans) and c.offset_trans >= 0.5 * sigma[k]:
                # the sigma is widened by the disagreement (uncertainty.widened)
                reasons.append(
                    f"the final pose is {c.offset_trans * 100:.1f} cm off its registration "
                    f"({bound})"
                )
            else:
                reasons.append(f"position held by IMU and odometry only ({bound})")
            continue
        status.append(CERTIFIED)
        reasons.append("")
    summary = _summary(status, reasons, stamps, cfg, ended_early, doubt)
    return Quality(status, reasons, checks, sigma, summary)


def position_sigma(covariances: FloatArray) -> FloatArray:
    """(N,) largest marginal position sigma of each pose (m); NaN where the covariance could
    not be computed."""
    pos = np.asarray(covariances, float)[:, 3:, 3:]
    sigma = np.full(len(pos), np.nan)
    ok = np.all(np.isfinite(pos), axis=(1, 2))
    if ok.any():
        sigma[ok] = np.sqrt(np.maximum(np.linalg.eigvalsh(pos[ok])[:, -1], 0.0))
    return sigma


def _held(frames: list[FrameTrust], stamps: FloatArray, max_gap: float) -> BoolArray:
    """Frames with a trusted registration, or inside a short gap between two of them where
    the scans only failed to fit (an occlusion, a fitness drop): a gap in which a
    registration jumped away from the prediction (the scan fits elsewhere too) or the run
    was lost is not bridged by the short-gap rule."""
    trusted = np.array([f.trusted for f in frames], bool)
    held = trusted.copy()
    idx = np.flatnonzero(trusted)
    for a, b in zip(idx[:-1], idx[1:], strict=True):
        if b - a > 1 and stamps[b] - stamps[a] <= max_gap + 1e-6:
            inside = frames[a + 1 : b]
            if all(f.state != "lost" and f.failure != "jump" for f in inside):
                held[a + 1 : b] = True
    return held


def _summary(
    status: list[str],
    reasons: list[str],
    stamps: FloatArray,
    cfg: EngineConfig,
    ended_early: str | None,
    doubt: str | None,
) -> dict[str, Any]:
    qc = cfg.quality
    n = len(status)
    counts = Counter(status)
    coverage = counts[CERTIFIED] / n if n else 0.0
    period = float(np.median(np.diff(stamps))) if n > 1 else 0.1
    segments = []
    longest = {BRIDGED: 0.0, LOST: 0.0}
    gap = 0.0
    for i0, i1 in _runs(status):
        kind = status[i0]
        seconds = float(stamps[i1 - 1] - stamps[i0] + period)
        if kind == CERTIFIED:
            continue
        longest[kind] = max(longest[kind], seconds)
        why = Counter(r for r in reasons[i0:i1]).most_common(1)[0][0]
        segments.append(
            {
                "status": kind,
                "frames": [i0, i1 - 1],
                "t": [float(stamps[i0]), float(stamps[i1 - 1])],
                "seconds": round(seconds, 3),
                "reason": why,
            }
        )
    for i0, i1 in _runs([s == CERTIFIED for s in status]):
        if status[i0] != CERTIFIED:
            gap = max(gap, float(stamps[i1 - 1] - stamps[i0] + period))
    why_not = []
    if ended_early:
        verdict = "fail"
        why_not.append(ended_early)
    elif n == 0 or coverage < qc.degraded_coverage:
        verdict = "fail"
    elif coverage < qc.pass_coverage or gap > qc.pass_max_gap or doubt:
        verdict = "degraded"
    else:
        verdict = "pass"
    if doubt:
        why_not.append(doubt)
    if coverage < qc.pass_coverage:
        why_not.append(
            f"certified coverage {coverage * 100:.1f} % < {qc.pass_coverage * 100:.1f} %"
        )
    if gap > qc.pass_max_gap:
        why_not.append(f"an uncertified gap of {gap:.1f} s > {qc.pass_max_gap:g} s")
    return {
        "verdict": verdict,
        "certified_coverage": round(coverage, 5),
        "frames": {CERTIFIED: counts[CERTIFIED], BRIDGED: counts[BRIDGED], LOST: counts[LOST]},
        "longest_gap_s": round(gap, 3),
        "longest_bridged_s": round(longest[BRIDGED], 3),
        "longest_lost_s": round(longest[LOST], 3),
        "segments": segments,
        "reasons": why_not,
        "thresholds": {
            "pass_coverage": qc.pass_coverage,
            "pass_max_gap_s": qc.pass_max_gap,
            "degraded_coverage": qc.degraded_coverage,
        },
    }
