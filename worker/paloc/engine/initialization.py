"""Initial pose of the first frame in the prior map: automatic global search or refinement.

Automatic: roll and pitch come from gravity (the accelerometer at the start; level without an
IMU), so the search is over position and yaw only. Position hypotheses lie on a grid over the
map's floors, found per grid cell (points with upward normals, grouped by height: ramps and
several storeys included), at the carrier's height above each floor (from the first scan's
ground, ``carrier_height``); each is tried at ``yaw_steps`` yaws.
All hypotheses are pre-scored against a dilated voxel occupancy of the map (share of a probe
of near, non-ground scan points that land near the map), coarse then fine, the best few are
refined by coarse-to-fine point-to-plane ICP, and the winner is accepted only if its inlier
share and rmse pass the thresholds, no distinct runner-up fits as well, and the scan pulls a
shifted pose back along every translation direction. A given pose skips the search and goes
straight to the refinement and the same tests. Failure is a ``PalocError`` that says what was
tried.

The hypotheses and their pre-score are in ``start_search``, the refinement and the acceptance
measurements in ``pose_verifier``; this module decides between the results.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.config import InitConfig
from paloc.engine.pose_verifier import Fit, SearchScan, Verifier, verifier
from paloc.engine.prior_map import PriorMap
from paloc.engine.start_search import (
    Region,
    SearchSetup,
    candidate_positions,
    probe_points,
    search_setup,
    search_starts,
)
from paloc.errors import PalocError

MAX_ALTERNATIVES = 8  # other places kept for confirming a start


class InitialisationError(PalocError):
    """No initial pose passed the verification test."""


class DegenerateStartError(InitialisationError):
    """The first scan fits the map at several places or along a whole line (a featureless
    corridor), so it cannot fix the start by itself.

    ``candidates`` holds one refined pose per family of equal fits (one per yaw and lateral
    place); each is right up to a slide along ``directions`` (world unit vectors; none when
    the places are discrete). A later scan that sees more can tell them apart
    (``relocalise``).
    """

    def __init__(self, message: str, candidates: list[FloatArray], directions: list[FloatArray]):
        super().__init__(message)
        self.candidates = candidates
        self.directions = directions


@dataclass
class InitResult:
    T: FloatArray
    method: str  # "automatic" | "given"
    fitness: float
    rmse: float
    hypotheses: int
    refined: int
    runner_up_fitness: float | None
    degenerate_axes: str = ""  # translation axes the first scan cannot fix (given pose only)
    # other distinct places that fit well (refined poses, best first): where the run may be if
    # its start is not confirmed by the first seconds of tracking
    alternatives: list[FloatArray] = field(default_factory=list)
    # a distinct place fits within ``confirm_margin``: later scans must confirm this one
    tentative: bool = False
    heights: list[float] = field(default_factory=list)  # carrier heights searched above the floors
    height_source: str = ""  # "config" | "scan ground" | "fallback"
    up_sources: list[str] = field(default_factory=list)  # the ways up searched (SearchSetup)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["T"] = np.asarray(self.T).round(6).tolist()
        d.pop("alternatives")
        return d


def _aligned(
    ver: Verifier, probe: FloatArray | None, starts: list[FloatArray], cfg: InitConfig
) -> list[FloatArray]:
    """Stage C: the best pre-scored hypotheses, each aligned by a few point-to-plane steps
    of the probe on the coarse map and ranked by the probe's fit at the fit gate; the best
    ``max_hypotheses_refined`` are refined in full.

    Indoors, walls and clutter are within a metre of almost everywhere: on a large building
    the pre-score at its 1 m tolerance gave a hundred wrong places 0.95-1.0 and the true one,
    a grid node 0.9 m off, 0.84 (316th). At the fit gate the wrong ones fit ~0.2 and the true
    one 0.9, but only once aligned.
    """
    if len(starts) <= cfg.max_hypotheses_refined:
        return starts
    assert probe is not None  # None only without a way up, and then there are no starts
    scored: list[tuple[float, FloatArray]] = []
    for T in starts:
        T_a = ver.register(probe, T, 1.0)
        scored.append((ver.fit(probe, T_a)[0], T_a))
    scored.sort(key=lambda s: s[0], reverse=True)
    return [T for _, T in scored[: cfg.max_hypotheses_refined]]


def _refined(
    ver: Verifier,
    scan: SearchScan,
    starts: list[FloatArray],
    aligned: list[FloatArray],
    cfg: InitConfig,
    margin: float,
) -> list[Fit]:
    """(T, fitness, rmse) of the aligned hypotheses refined in full; when none of them fits,
    the pre-score's best as they were too: outdoors a sparse probe can align away from the
    true place (a quadruped's low VLP-16 on a campus), where the pre-score's ranking held it.
    Only then, so that a start found by stage C is judged against the same runner-ups."""
    results: list[Fit] = []
    for T in aligned:
        results.append(ver.refine(scan, T, _skip_below(results, cfg, margin)))
    if aligned is not starts and max(r[1] for r in results) < cfg.min_fitness:
        for T in starts[: cfg.max_hypotheses_refined]:
            results.append(ver.refine(scan, T, _skip_below(results, cfg, margin)))
    return results


def initialise(
    prior: PriorMap,
    scan_body: FloatArray,
    cfg: InitConfig,
    acc_body: FloatArray | None = None,
    given: FloatArray | None = None,
    threads: int = 2,
    region: Region | None = None,
    confirm: bool = False,
) -> InitResult:
    """Automatic search or refinement, verified; also refuses starts the first scan cannot fix
    (a featureless corridor: any position along it fits equally) and ambiguous ones (two
    distinct poses fit equally well), instead of returning an arbitrary one.

    ``region`` restricts the automatic search, and the poses it accepts, to where a lost run
    can be (its relocalisation around the prediction). ``confirm``: a start that is not
    clearly better than a distinct runner-up (``confirm_margin``) is returned ``tentative``,
    with the other places that fit as ``alternatives``, for later scans to confirm (a hall of
    identical pillars fits the first scan at several of them).
    """
    ver = verifier(prior, cfg, threads)
    scan = SearchScan(scan_body, cfg)
    if given is not None:
        return _refine_given(ver, scan, np.asarray(given, float), cfg)
    setup = search_setup(scan_body, acc_body, cfg, every_height=region is None)
    margin = cfg.confirm_margin if confirm else cfg.ambiguity_margin
    results, n_tried = _search(ver, scan, prior, cfg, setup, region, margin)
    if region is not None:  # a refinement may slide out of the envelope: not the run's place
        results = [r for r in results if region.contains(r[0])]
        if not results:
            raise InitialisationError("relocalisation: no hypothesis stays near the prediction")
    results.sort(key=lambda r: (r[1], -r[2]), reverse=True)
    if results[0][1] >= cfg.min_fitness and ver.weak_directions(scan, results[0][0]):
        results = _search_along_weak_directions(ver, scan, results, cfg, margin)
    T, fit, rmse = results[0]
    runner = _runner_up(results)
    if fit < cfg.min_fitness or rmse > cfg.max_rmse:
        raise InitialisationError(
            f"initial pose: no hypothesis fits the map ({n_tried} tried, best inlier share "
            f"{fit:.2f} < {cfg.min_fitness} or rmse {rmse:.3f} m > {cfg.max_rmse}); does the map "
            "cover the start of the sequence? Give --initial-pose to help"
        )
    if runner is not None and runner > fit - cfg.ambiguity_margin:
        directions = ver.weak_directions(scan, T)
        raise DegenerateStartError(
            f"initial pose: ambiguous, two distinct poses fit the map equally (inlier share "
            f"{fit:.3f} and {runner:.3f}); give --initial-pose",
            _families(results, directions, margin),
            directions,
        )
    free = ver.free_directions(scan, T)
    if free:
        axes = "".join(sorted({axis for axis, _ in free}))
        raise DegenerateStartError(
            f"initial pose: the first scan cannot fix the position along {axes} (degenerate "
            "place, e.g. a featureless corridor); give --initial-pose",
            _families(results, [d for _, d in free], margin),
            [d for _, d in free],
        )
    tentative = runner is not None and runner > fit - margin
    alternatives = _families(results, [], margin if tentative else fit - cfg.min_fitness)
    return InitResult(
        T,
        "automatic",
        fit,
        rmse,
        int(n_tried),
        len(results),
        runner,
        alternatives=alternatives[1 : 1 + MAX_ALTERNATIVES],
        tentative=tentative,
        heights=[round(h, 3) for h in setup.heights],
        height_source=setup.height_source,
        up_sources=setup.up_sources,
    )


def _refine_given(
    ver: Verifier, scan: SearchScan, given: FloatArray, cfg: InitConfig
) -> InitResult:
    """A given pose refined, under the same fit and rmse tests as a found one."""
    T, fit, rmse = ver.refine(scan, given)
    if fit < cfg.min_fitness or rmse > cfg.max_rmse:
        raise InitialisationError(
            f"initial pose: the given pose does not fit the map after refinement "
            f"(inlier share {fit:.2f} < {cfg.min_fitness} "
            f"or rmse {rmse:.3f} m > {cfg.max_rmse})"
        )
    return InitResult(T, "given", fit, rmse, 1, 1, None, ver.unpulled_axes(scan, T))


def _search(
    ver: Verifier,
    scan: SearchScan,
    prior: PriorMap,
    cfg: InitConfig,
    setup: SearchSetup,
    region: Region | None,
    margin: float,
) -> tuple[list[Fit], int]:
    """(T, fitness, rmse) of the refined hypotheses of ``setup``, and how many were tried:
    the pre-score of every (position, yaw) per way up, the best aligned and refined."""
    centers = candidate_positions(prior, cfg, setup.heights, region)
    if len(centers) == 0:
        where = " near the prediction" if region is not None else ""
        raise InitialisationError(
            f"initial pose: the map has no floor-like surface to search over{where}"
        )
    occ = ver.occupancy(cfg.probe_tolerance / 2)
    starts: list[FloatArray] = []
    n_tried, probe = 0, None
    for R0 in setup.rotations:
        probe_r = probe_points(scan.coarse, R0, cfg, setup.heights[0])
        found, n = search_starts(occ, centers, R0, probe_r, cfg, region)
        starts, n_tried = starts + found, n_tried + n
        probe = probe_r if probe is None else probe
    return _refined(ver, scan, starts, _aligned(ver, probe, starts, cfg), cfg, margin), n_tried


def _families(results: list[Fit], directions: list[FloatArray], margin: float) -> list[FloatArray]:
    """One pose per family of fits within ``margin`` of the best (best first): poses that
    differ only by a slide along ``directions`` are one family."""
    best = results[0][1]
    out: list[FloatArray] = []
    for T, fit, rmse in results:
        if fit < best - margin or not np.isfinite(rmse):
            continue
        for S in out:
            off = T[:3, 3] - S[:3, 3]
            for d in directions:
                off = off - (off @ d) * d
            if yaw_between(T, S) < 0.2 and np.linalg.norm(off) < 0.5:
                break
        else:
            out.append(T)
    return out


def relocalise(
    prior: PriorMap,
    scan_body: FloatArray,
    starts: list[tuple[FloatArray, list[FloatArray]]],
    cfg: InitConfig,
    threads: int = 2,
    family_margin: float | None = None,
) -> InitResult | None:
    """The pose of a later scan of a run whose start was not certain, or None while it is
    not yet certain.

    ``starts``: (pose estimate, world directions it may be off along) per family of the
    start; each is refined and slid along its directions, and the result must pass the same
    tests as the first scan (fit, no equal runner-up, pulled back along every direction).
    A distinct place reached from another family must fit less well by ``family_margin``
    (default the ambiguity margin): two places that fit a later scan alike are no vote.
    """
    ver = verifier(prior, cfg, threads)
    scan = SearchScan(scan_body, cfg)
    results: list[Fit] = []
    family: list[int] = []
    for i, (T, directions) in enumerate(starts):
        results.append(ver.refine(scan, np.asarray(T, float), _skip_below(results, cfg)))
        for d in directions:
            results += ver.slide(scan, np.asarray(T, float), d, _skip_below(results, cfg))
        family += [i] * (len(results) - len(family))
    order = sorted(range(len(results)), key=lambda j: (results[j][1], -results[j][2]), reverse=True)
    results, family = [results[j] for j in order], [family[j] for j in order]
    T, fit, rmse = results[0]
    runner = _runner_up([r for r, f in zip(results, family, strict=True) if f == family[0]])
    if fit < cfg.min_fitness or rmse > cfg.max_rmse:
        return None
    if runner is not None and runner > fit - cfg.ambiguity_margin:
        return None
    margin = cfg.ambiguity_margin if family_margin is None else family_margin
    others = [
        r[1]
        for r, f in zip(results, family, strict=True)
        if f != family[0]
        and (np.linalg.norm(r[0][:3, 3] - T[:3, 3]) > 1.0 or yaw_between(r[0], T) > 0.2)
    ]
    if others and max(others) > fit - margin:
        return None
    if ver.unpulled_axes(scan, T):
        return None
    return InitResult(T, "deferred", fit, rmse, len(results), len(results), runner)


def _runner_up(results: list[Fit]) -> float | None:
    """Fitness of the best result more than 1 m from the first (best) one."""
    T = results[0][0]
    return next((r[1] for r in results[1:] if np.linalg.norm(r[0][:3, 3] - T[:3, 3]) > 1.0), None)


def yaw_between(A: FloatArray, B: FloatArray) -> float:
    """Absolute yaw difference of two poses, rad."""
    d = np.arctan2(A[1, 0], A[0, 0]) - np.arctan2(B[1, 0], B[0, 0])
    return float(abs(np.angle(np.exp(1j * d))))


def _skip_below(results: list[Fit], cfg: InitConfig, margin: float | None = None) -> float:
    """Fitness a hypothesis must be able to reach to matter: neither the best nor a runner-up
    close enough (``margin``, default the ambiguity margin) to make the start ambiguous."""
    best = max((r[1] for r in results if np.isfinite(r[2])), default=0.0)
    margin = cfg.ambiguity_margin if margin is None else margin
    return max(best - margin - cfg.prune_slack, 0.0)


def _search_along_weak_directions(
    ver: Verifier, scan: SearchScan, results: list[Fit], cfg: InitConfig, margin: float
) -> list[Fit]:
    """The best fit is weak along some direction (a corridor): slide each distinct-yaw good
    fit along its weak directions and return all refined poses, best first. Where the scan
    fits anywhere along the line, the hypotheses the pre-score picked are arbitrary points
    of it; the slide finds the place where the few distinguishing points fit too, or many
    equal places (refused as ambiguous or degenerate). Both yaws of a symmetric corridor are
    slid, so a mirror place that fits as well still trips the ambiguity test."""
    best_fit = results[0][1]
    seeds: list[FloatArray] = []
    for T, fit, _ in results:
        yaw = np.arctan2(T[1, 0], T[0, 0])
        if fit < best_fit - cfg.slide_fit_margin:
            break
        if all(
            abs(np.angle(np.exp(1j * (yaw - np.arctan2(S[1, 0], S[0, 0]))))) > 0.2 for S in seeds
        ):
            seeds.append(T)
    out = list(results)
    for T in seeds:
        for d in ver.weak_directions(scan, T):
            out += ver.slide(scan, T, d, _skip_below(out, cfg, margin))
    out.sort(key=lambda r: (r[1], -r[2]), reverse=True)
    return out
