"""Array types for annotations: numpy's ``NDArray`` of the dtypes paloc computes in.

Shapes are not part of the type (numpy cannot express (N, 3) yet): the names and docstrings
say them, as before.
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

FloatArray: TypeAlias = NDArray[np.float64]
IntArray: TypeAlias = NDArray[np.intp]  # indices (searchsorted, flatnonzero, arange)
BoolArray: TypeAlias = NDArray[np.bool_]  # masks
