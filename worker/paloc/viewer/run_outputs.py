"""Read the files of a finished run directory into arrays the scene builder can use directly.

Diagnostics rows are matched to poses by their ``frame`` column (the graph index), not by row
order, because scans dropped for too few points appear in the CSV with frame -1 and no pose.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paloc.core.trajectory import Trajectory
from paloc.errors import InputFileError

MAP_MODES = ("full", "partial", "skipped")


@dataclass
class Diagnostics:
    """Per-pose map-factor diagnostics, one entry per trajectory pose (index = graph frame)."""

    mode: np.ndarray  # (N,) str: full / partial / skipped / disabled / "" (no row)
    ratios: np.ndarray  # (N, 3) s_x, s_y, s_z in [0, 1]; NaN where no degeneracy analysis ran
    flagged: np.ndarray  # (N,) str: the flagged translation axes, e.g. "x" or "xz"
    status: np.ndarray  # (N,) str: certified / bridged / lost from the verdict, "" (no column)
    status_reason: np.ndarray  # (N,) str
    fitness: np.ndarray  # (N,) map registration fitness; NaN where none ran
    d_e: np.ndarray  # (N,) degeneracy measure D_e; NaN where none ran

    @classmethod
    def empty(cls, n: int) -> Diagnostics:
        def text() -> np.ndarray:
            return np.full(n, "", dtype=object)

        return cls(
            text(),
            np.full((n, 3), np.nan),
            text(),
            text(),
            text(),
            np.full(n, np.nan),
            np.full(n, np.nan),
        )

    @property
    def has_status(self) -> bool:
        """Whether the run carries the per-frame verdict (older engines wrote none)."""
        return bool((self.status != "").any())


@dataclass
class FrameScans:
    """A sample of the run's own scans (``scans.npz``, body frame), for the current-scan
    overlay: frame ``frames[i]`` has ``points[offsets[i]:offsets[i + 1]]``."""

    frames: np.ndarray  # (M,) increasing frame indices
    offsets: np.ndarray  # (M + 1,)
    points: np.ndarray  # (P, 3) float32

    @classmethod
    def read(cls, path: Path, n: int) -> FrameScans:
        try:
            with np.load(path) as npz:
                frames, offsets, points = npz["frames"], npz["offsets"], npz["points"]
        except (OSError, ValueError, KeyError) as error:
            raise InputFileError(path, f"cannot read the frames' scans ({error})") from error
        ok = (
            frames.ndim == 1
            and offsets.shape == (len(frames) + 1,)
            and points.ndim == 2
            and points.shape[1] == 3
            and (len(frames) == 0 or (offsets[0] == 0 and offsets[-1] == len(points)))
            and bool(np.all(np.diff(offsets) >= 0))
            and bool(np.all(np.diff(frames) > 0))
            and (len(frames) == 0 or (frames[0] >= 0 and frames[-1] < n))
        )
        if not ok:
            raise InputFileError(path, f"not a scan sample of a {n}-pose trajectory")
        return cls(frames.astype(np.int64), offsets.astype(np.int64), points)

    def at(self, k: int) -> tuple[int, np.ndarray]:
        """The latest sampled frame at or before ``k`` and its points (-1 and none before the
        first)."""
        i = int(np.searchsorted(self.frames, k, side="right")) - 1
        if i < 0:
            return -1, self.points[:0]
        return int(self.frames[i]), self.points[self.offsets[i] : self.offsets[i + 1]]


@dataclass
class RunOutputs:
    run_dir: Path
    trajectory: Trajectory
    odometry: Trajectory | None
    covariance: np.ndarray | None  # (N, 6, 6) [rot, trans]
    diagnostics: Diagnostics
    assembled_map: np.ndarray | None  # (M, 3) float64
    prior_map: Path | None
    run_info: dict
    warnings: list[str]
    scans: FrameScans | None = None  # the run's own scans (older engines wrote none)

    def __len__(self) -> int:
        return len(self.trajectory)

    @property
    def quality(self) -> dict:
        """The run's verdict block from run.json (empty for engines that wrote none)."""
        block = self.run_info.get("quality")
        return block if isinstance(block, dict) else {}


def _float(text: str | None) -> float:
    try:
        return float(text) if text not in (None, "") else np.nan
    except ValueError:
        return np.nan


def read_diagnostics(path: Path, n: int) -> Diagnostics:
    """Diagnostics CSV -> per-pose arrays of length ``n`` (poses without a row stay empty)."""
    diag = Diagnostics.empty(n)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise InputFileError(path, f"cannot read diagnostics: {error}") from error
    if rows and not {"frame", "map_mode"} <= set(rows[0]):
        raise InputFileError(path, "diagnostics CSV has no 'frame'/'map_mode' columns")
    for line, row in enumerate(rows, start=2):
        try:
            k = int(row["frame"])
        except (TypeError, ValueError):
            raise InputFileError(
                path, f"line {line}: frame {row['frame']!r} is not an integer"
            ) from None
        if not 0 <= k < n:
            continue  # scan_skipped rows (frame -1) have no pose
        diag.mode[k] = row.get("map_mode") or ""
        diag.ratios[k] = [_float(row.get(f"s_{a}")) for a in "xyz"]
        diag.flagged[k] = row.get("flagged_axes") or ""
        diag.status[k] = row.get("status") or ""
        diag.status_reason[k] = row.get("status_reason") or ""
        diag.fitness[k] = _float(row.get("fitness"))
        diag.d_e[k] = _float(row.get("d_e"))
    return diag


def _read_points(path: Path) -> np.ndarray:
    from paloc.io.map_loader import load_map

    return load_map(path).points


def load_run(run_dir: str | Path, map_path: str | Path | None = None) -> RunOutputs:
    """Everything the viewer shows from ``run_dir``; only ``trajectory.tum`` is required.

    The prior map is ``map_path`` if given, else the ``map`` recorded in ``run.json``; it is
    returned as a path (not loaded) so the caller decides the resolution.
    """
    from paloc.io.trajectory_io import read_tum

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputFileError(run_dir, "not a run directory")
    traj_path = run_dir / "trajectory.tum"
    if not traj_path.is_file():
        raise InputFileError(traj_path, "missing: the run has no trajectory (unfinished?)")
    trajectory = read_tum(traj_path)
    if len(trajectory) < 2:
        raise InputFileError(traj_path, f"{len(trajectory)} pose(s); the viewer needs at least 2")
    n = len(trajectory)

    run_info: dict = {}
    info_path = run_dir / "run.json"
    if info_path.is_file():
        try:
            run_info = json.loads(info_path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise InputFileError(info_path, f"not valid JSON ({error})") from error

    odo_path = run_dir / "odometry.tum"
    odometry = read_tum(odo_path) if odo_path.is_file() else None

    covariance = None
    cov_path = run_dir / "covariance.npy"
    if cov_path.is_file():
        covariance = np.load(cov_path)
        if covariance.shape != (n, 6, 6):
            raise InputFileError(cov_path, f"shape {covariance.shape}, expected ({n}, 6, 6)")

    diag_path = run_dir / "diagnostics.csv"
    diagnostics = read_diagnostics(diag_path, n) if diag_path.is_file() else Diagnostics.empty(n)

    warnings: list[str] = []
    map_file = run_dir / "map.pcd"
    assembled = None
    if map_file.is_file():
        try:
            assembled = _read_points(map_file)
        except InputFileError as error:  # e.g. an empty map of a run with no usable scans
            warnings.append(f"assembled map not shown: {error}")

    scans_path = run_dir / "scans.npz"
    scans = FrameScans.read(scans_path, n) if scans_path.is_file() else None

    prior: Path | None = None
    if map_path is not None:
        prior = Path(map_path)
        if not prior.is_file():
            raise InputFileError(prior, "prior map not found")
    elif run_info.get("map"):
        recorded = Path(run_info["map"])
        if recorded.is_file():
            prior = recorded
        else:  # the run is still worth viewing without it
            warnings.append(f"prior map {recorded} (from run.json) not found; pass --map")
    else:
        warnings.append("no prior map: run.json does not name one; pass --map")
    return RunOutputs(
        run_dir,
        trajectory,
        odometry,
        covariance,
        diagnostics,
        assembled,
        prior,
        run_info,
        warnings,
        scans,
    )
