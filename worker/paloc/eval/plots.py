"""Report figures (matplotlib Agg, each saved as PNG and SVG).

Figures: top view of the trajectories coloured by APE, APE over time, RPE box plots per delta,
the engine's per-frame degeneracy timeline (from its diagnostics CSV), and the map error
histogram. Every function takes an output stem and returns the files written.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from paloc.errors import InputFileError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from paloc.eval.map_metrics import MapEvaluation
    from paloc.eval.trajectory_eval import TrajectoryEvaluation


def _figure(
    width: float = 8.0, height: float = 5.0, rows: int = 1, cols: int = 1, sharex: bool = False
) -> tuple[Figure, Any]:
    """(figure, axes) on the Agg backend; axes is one Axes for 1x1, else an array (so Any,
    as matplotlib types it)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt.subplots(rows, cols, figsize=(width, height), sharex=sharex, constrained_layout=True)


def _save(fig: Figure, stem: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    stem.parent.mkdir(parents=True, exist_ok=True)
    files = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    fig.savefig(files[0], dpi=120)
    fig.savefig(files[1])
    plt.close(fig)
    return files


def plot_trajectories_top(ev: TrajectoryEvaluation, stem: Path) -> list[Path]:
    """x-y view: full reference in grey, matched aligned estimate coloured by APE (m)."""
    from matplotlib.collections import LineCollection

    fig, ax = _figure(7, 6)
    ref = ev.association.ref.positions
    est = ev.est_aligned.positions
    err = ev.ape["translation"].error
    ax.plot(ref[:, 0], ref[:, 1], color="0.6", lw=1.5, label="reference")
    seg = np.stack([est[:-1, :2], est[1:, :2]], axis=1)
    lc = LineCollection(list(seg), cmap="viridis", linewidths=1.5)  # a sequence of lines
    lc.set_array(0.5 * (err[:-1] + err[1:]))
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, label="APE translation [m]")
    ax.plot([], [], color=lc.cmap(0.5), label=f"estimate ({ev.alignment.method} alignment)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best")
    ax.set_title("Top view, estimate coloured by APE")
    return _save(fig, stem)


def plot_error_over_time(ev: TrajectoryEvaluation, stem: Path) -> list[Path]:
    fig, (ax1, ax2) = _figure(9, 5, rows=2, sharex=True)
    t = ev.association.ref.timestamps
    t = t - t[0]
    for ax, key, label in (
        (ax1, "translation", "APE translation [m]"),
        (ax2, "rotation_angle_deg", "APE rotation [deg]"),
    ):
        res = ev.ape[key]
        ax.plot(t, res.error, lw=1)
        ax.axhline(
            res.stats["rmse"], color="tab:red", ls="--", lw=1, label=f"rmse {res.stats['rmse']:.4g}"
        )
        ax.set_ylabel(label)
        ax.legend(loc="upper right")
    ax2.set_xlabel("time since first matched pose [s]")
    return _save(fig, stem)


def plot_rpe_boxes(ev: TrajectoryEvaluation, stem: Path) -> list[Path]:
    fig, axes = _figure(9, 4, cols=2)
    for ax, key, label in (
        (axes[0], "translation", "RPE translation [m]"),
        (axes[1], "rotation_angle_deg", "RPE rotation [deg]"),
    ):
        results = ev.rpe[key]
        ax.boxplot([r.error for r in results], showfliers=False)
        ax.set_xticks(range(1, len(results) + 1), [f"{r.delta:g} {r.delta_unit}" for r in results])
        ax.set_xlabel("delta")
        ax.set_ylabel(label)
    return _save(fig, stem)


NUMERIC_DIAG = ("d_e", "s_x", "s_y", "s_z", "fitness", "inliers")


def read_diagnostics(path: Path) -> dict[str, NDArray[Any]]:
    """Columns of the engine's per-frame CSV; needs ``t``, uses whichever others exist.

    Names are matched case-insensitively; ``map_factor`` and ``map_mode`` are synonyms.
    """
    try:
        with path.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputFileError(path, f"cannot read diagnostics CSV: {exc}") from exc
    if not rows:
        raise InputFileError(path, "diagnostics CSV has no rows")
    cols = {k.strip().lower(): k for k in rows[0] if k}
    if "t" not in cols:
        raise InputFileError(path, f"diagnostics CSV needs a 't' column; has {sorted(cols)}")
    out: dict[str, NDArray[Any]] = {}  # float64 columns, and map_factor's strings
    for name in ("t", *NUMERIC_DIAG):
        if name in cols:
            values = []
            for line, row in enumerate(rows, start=2):
                raw = (row.get(cols[name]) or "").strip()
                try:
                    values.append(float(raw) if raw else np.nan)
                except ValueError:
                    raise InputFileError(
                        path, f"line {line}: column {name!r} value {raw!r} is not a number"
                    ) from None
            out[name] = np.asarray(values)
    mode_col = cols.get("map_factor") or cols.get("map_mode")
    if mode_col:
        out["map_factor"] = np.asarray([(r.get(mode_col) or "").strip() for r in rows])
    return out


MODE_COLOURS = {"full": "tab:green", "partial": "tab:orange", "skipped": "tab:red"}


def plot_degeneracy(diag_path: Path, stem: Path) -> list[Path]:
    """Timeline of D_e, per-axis localizability s_x/s_y/s_z and the map-factor mode."""
    d = read_diagnostics(Path(diag_path))
    t = d["t"] - np.nanmin(d["t"])
    panels = [
        k
        for k, present in (("d_e", "d_e" in d), ("s", any(f"s_{a}" in d for a in "xyz")))
        if present
    ]
    n = len(panels) + ("map_factor" in d)
    if n == 0:
        raise InputFileError(diag_path, "diagnostics CSV has none of d_e, s_x/s_y/s_z, map_factor")
    fig, axes = _figure(9, 1.8 + 1.6 * n, rows=n, sharex=True)
    axes = np.atleast_1d(axes)
    k = 0
    if "d_e" in panels:
        axes[k].plot(t, d["d_e"], lw=1, color="tab:purple")
        axes[k].set_ylabel("D_e")
        k += 1
    if "s" in panels:
        for a in "xyz":
            if f"s_{a}" in d:
                axes[k].plot(t, d[f"s_{a}"], lw=1, label=f"s_{a}")
        axes[k].set_ylabel("localizability")
        axes[k].legend(loc="upper right", ncol=3)
        k += 1
    if "map_factor" in d:
        modes = d["map_factor"]
        names = list(dict.fromkeys(m for m in modes if m))
        for i, m in enumerate(names):
            sel = modes == m
            axes[k].scatter(
                t[sel],
                np.full(sel.sum(), i),
                s=6,
                marker="|",
                color=MODE_COLOURS.get(m, f"C{i + 3}"),
            )
        axes[k].set_yticks(range(len(names)), names)
        axes[k].set_ylabel("map factor")
    axes[-1].set_xlabel("time [s]")
    return _save(fig, stem)


def plot_map_histogram(mev: MapEvaluation, stem: Path) -> list[Path]:
    """Histogram of est -> reference NN distances up to icp_max_distance, with thresholds."""
    fig, ax = _figure(8, 4)
    d = mev.d_est[mev.d_est <= mev.options.icp_max_distance]
    ax.hist(d, bins=100, color="tab:blue")
    for tau in mev.options.thresholds:
        ax.axvline(tau, color="tab:red", ls="--", lw=0.8)
    ax.set_xlabel("distance to nearest reference point [m]")
    ax.set_ylabel("points")
    ax.set_title(
        f"{len(d)} of {mev.n_est} estimated points within "
        f"{mev.options.icp_max_distance:g} m; dashed: thresholds"
    )
    return _save(fig, stem)
