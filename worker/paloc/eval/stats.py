"""Summary statistics of an error array, with the same definitions as evo.

rmse = sqrt(mean(e²)), sse = Σe², std is the population standard deviation (ddof = 0).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

STAT_NAMES = ("rmse", "mean", "median", "std", "min", "max", "sse")


def statistics(error: ArrayLike) -> dict[str, float]:
    """Statistics of a non-empty 1-D error array as plain floats (JSON-ready)."""
    e = np.asarray(error, dtype=np.float64)
    if e.size == 0:
        raise ValueError("statistics of an empty error array")
    sq = e * e
    return {
        "rmse": float(np.sqrt(np.mean(sq))),
        "mean": float(np.mean(e)),
        "median": float(np.median(e)),
        "std": float(np.std(e)),
        "min": float(np.min(e)),
        "max": float(np.max(e)),
        "sse": float(np.sum(sq)),
        "n": int(e.size),
    }
