"""What the factor graph does when a solve fails numerically, and how it tells.

A velocity or bias that only a missing or degenerate factor would have fixed makes the system
indeterminate; ISAM2 then raises, or returns NaN. The graph stabilises itself with weak priors
on the variable the solver named (or on the newest states) and solves again, and when that
does not help it starts a new segment (``graph.PalocGraph``); this module holds the pieces:
reading the variable out of gtsam's message, the one line that says what failed, the weak
priors and the finiteness check.
"""

from __future__ import annotations

import re
from typing import Any

import gtsam
import numpy as np

from paloc.engine.config import ImuConfig

# A failed ISAM2 update names the variable it could not eliminate ("Symbol: v123").
_SYMBOL = re.compile(r"Symbol: ([a-z])(\d+)")
# ... after the key's number: "... near variable\n8502796096475496533 (Symbol: v85)."
_KEY = re.compile(r"\s*\d{6,}\s*(\(Symbol: [a-z]\d+\))?\.?\s*$")


def named_keys(message: str) -> list[int]:
    """The key of the variable a failed solve names in its message (none if it names none)."""
    match = _SYMBOL.search(message)
    return [gtsam.Symbol(match.group(1), int(match.group(2))).key()] if match else []


def describe(error: Exception) -> str:
    """One line for a failed solve: gtsam's first line, with the variable it names
    ("Indeterminate linear system detected while working near variable v85")."""
    text = str(error).strip()
    line = _KEY.sub("", text.splitlines()[0]) if text else type(error).__name__
    symbol = _SYMBOL.search(text)
    if symbol and f"{symbol.group(1)}{symbol.group(2)}" not in line:
        line = f"{line} {symbol.group(1)}{symbol.group(2)}"
    return line or type(error).__name__


def stabilising_priors(
    keys: list[int], estimate: gtsam.Values, initial: gtsam.Values, ic: ImuConfig
) -> list[gtsam.NonlinearFactor]:
    """A weak prior on each of ``keys`` at its estimate (else its initial value): 1 m / 1 rad
    on poses, 1 m/s on velocities, the bias prior on biases, 1 m on the gravity point."""
    factors: list[gtsam.NonlinearFactor] = []
    for key in keys:
        sym = gtsam.Symbol(key)
        value = typed_value(estimate if estimate.exists(key) else initial, key)
        char = chr(sym.chr())
        factor: gtsam.NonlinearFactor
        if char == "x":
            factor = gtsam.PriorFactorPose3(
                key, value, gtsam.noiseModel.Diagonal.Sigmas(np.array([1.0] * 3 + [1.0] * 3))
            )
        elif char == "v":
            factor = gtsam.PriorFactorVector(key, value, gtsam.noiseModel.Isotropic.Sigma(3, 1.0))
        elif char == "b":
            sig = np.array([ic.bias_prior_acc] * 3 + [ic.bias_prior_gyr] * 3)
            factor = gtsam.PriorFactorConstantBias(
                key, value, gtsam.noiseModel.Diagonal.Sigmas(sig)
            )
        else:
            factor = gtsam.PriorFactorPoint3(key, value, gtsam.noiseModel.Isotropic.Sigma(3, 1.0))
        factors.append(factor)
    return factors


def typed_value(values: gtsam.Values, key: int) -> Any:
    """The typed value of ``key`` (the states this graph holds): a Pose3, a vector (velocity,
    gravity) or a ConstantBias, by the key's letter, so Any to the caller."""
    char = chr(gtsam.Symbol(key).chr())
    if char == "x":
        return values.atPose3(key)
    if char == "v":
        return values.atVector(key)
    if char == "b":
        return values.atConstantBias(key)
    return values.atPoint3(key)


def check_finite(values: gtsam.Values, keys: list[int]) -> None:
    """A solve that produced NaN or inf is a failure too (gtsam does not always say so)."""
    for key in keys:
        if not values.exists(key):
            continue
        sym = gtsam.Symbol(key)
        char = chr(sym.chr())
        if char == "x":
            v = values.atPose3(key).matrix()
        elif char == "b":
            v = values.atConstantBias(key).vector()
        else:
            v = np.asarray(typed_value(values, key))
        if not np.all(np.isfinite(v)):
            raise RuntimeError(f"non-finite solution (Symbol: {char}{sym.index()})")
