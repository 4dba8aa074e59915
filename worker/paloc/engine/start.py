"""The start (Fig. 3, initialisation): the pose of the first usable frame in the prior map.

Automatic (global search, verified) or given (refined, verified). A start the first scan
cannot fix, because several places fit it or a featureless passage fits it anywhere along its
length, is refused here (``DegenerateStartError``); ``deferred_start.deferred_start`` places it
later.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.config import EngineConfig
from paloc.engine.frames import FrameSource
from paloc.engine.initialization import InitResult, initialise
from paloc.engine.inputs import Inputs
from paloc.errors import InputFileError


@dataclass
class Start:
    """Frame 0 of a tracking pass: its pose, the first-pose prior, and how it was found."""

    T: FloatArray
    cov: FloatArray | None  # 6x6 first-pose prior (gtsam order); None: the graph's default
    info: dict[str, Any]  # run.json["initialisation"]: the report, never read to decide
    method: str  # "automatic" | "given" | "deferred"
    tentative: bool = False  # another place fits nearly as well: later scans must confirm
    warnings: list[str] = field(default_factory=list)
    # other places that fit the first scan
    alternatives: list[FloatArray] = field(default_factory=list)

    @classmethod
    def of(
        cls, init: InitResult, alternatives: list[FloatArray] | None = None, **report: Any
    ) -> Start:
        """The start an initialisation found; ``report`` adds to its run.json entry."""
        info = {**init.to_dict(), **report}
        return cls(init.T, None, info, init.method, init.tentative, alternatives=alternatives or [])


@dataclass
class FirstScan:
    """The first usable scan, deskewed in the body frame, and gravity around it."""

    stamp: float
    points: FloatArray
    acc: FloatArray | None


def first_scan(inputs: Inputs, cancel: Callable[[], bool] | None = None) -> FirstScan:
    """The first scan with enough valid points, stepped by a fresh front end (the tracking
    pass steps the same scan the same way)."""
    for frame in FrameSource(inputs, cancel=cancel):
        stamp = frame.scan.stamp
        return FirstScan(stamp, frame.step.points, inputs.accel_mean(stamp))
    raise InputFileError(
        inputs.bag,
        f"no usable scan on {inputs.reader.lidar_topic} (all had too few points or none in range)",
    )


def keep_given(
    init: InitResult, given: FloatArray, cfg: EngineConfig
) -> tuple[FloatArray, FloatArray]:
    """The refined first pose with the given position along the axes the scan cannot fix,
    and a first-pose prior that holds it there.

    Along a passage only the caller knows where the run starts: the refinement and the graph
    would otherwise move it by centimetres on noise (the prior's 5 cm sigma let it drift 7 cm
    on a quadruped run that never leaves the passage).
    """
    T = np.array(init.T, float)
    R, p_given = T[:3, :3], np.asarray(given, float)[:3, 3]
    body = R.T @ (T[:3, 3] - p_given)
    axes = ["xyz".index(a) for a in init.degenerate_axes]
    body[axes] = 0.0
    T[:3, 3] = p_given + R @ body
    g = cfg.graph
    sig = np.array([g.prior_sigma_rot] * 3 + [g.prior_sigma_trans] * 3)
    sig[[3 + a for a in axes]] = cfg.init.given_free_sigma
    return T, np.diag(sig**2)


def given_start(inputs: Inputs, first: FirstScan, given: FloatArray, warn: bool = True) -> Start:
    """A given pose, refined by the first scan and verified; kept along the axes the scan
    cannot fix (with a warning when the caller gave it)."""
    cfg = inputs.cfg
    init = initialise(inputs.prior, first.points, cfg.init, first.acc, given, cfg.num_threads)
    start = Start.of(init)
    if init.degenerate_axes:
        if warn:
            start.warnings.append(
                f"the start is degenerate along {init.degenerate_axes}: the given initial "
                "pose is kept there, the map cannot confirm it"
            )
        start.T, start.cov = keep_given(init, given, cfg)
    return start


def place_start(inputs: Inputs, first: FirstScan, given: FloatArray | None) -> Start:
    """Frame 0: the given pose refined, or the automatic search. Raises
    ``DegenerateStartError`` when the first scan cannot fix the start (the caller may defer
    it, ``deferred_start.deferred_start``) and ``InitialisationError`` when nothing fits."""
    if given is not None:
        return given_start(inputs, first, given)
    cfg = inputs.cfg
    confirm = cfg.init.deferred and cfg.init.confirm_margin > 0
    init = initialise(
        inputs.prior, first.points, cfg.init, first.acc, None, cfg.num_threads, confirm=confirm
    )
    return Start.of(init, init.alternatives)
