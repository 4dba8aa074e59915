"""Whether a failed computation is worth another attempt.

Permanent: the input cannot work (a ``PalocError``) or the engine raised on it, which it will
do again on the same input; the run fails at once with a one-line reason. Transient: the
process was killed, ran out of memory or hit an I/O error, which another attempt (perhaps on
another worker) may not; those are retried up to ``PALOC_MAX_ATTEMPTS``.
"""

from __future__ import annotations

import signal
from typing import Literal

from paloc.errors import PalocError

Kind = Literal["permanent", "transient"]
TRANSIENT_ERRORS: tuple[type[BaseException], ...] = (
    MemoryError,
    OSError,
    SystemExit,
    KeyboardInterrupt,
)


def classify(error: BaseException) -> Kind:
    if isinstance(error, PalocError):
        return "permanent"
    return "transient" if isinstance(error, TRANSIENT_ERRORS) else "permanent"


def describe(error: BaseException) -> str:
    """The reason shown on the run: the input problem itself, or which engine error."""
    if isinstance(error, PalocError):
        return str(error)
    first = next((line for line in str(error).splitlines() if line.strip()), "")
    return f"the engine failed on this input ({type(error).__name__}: {first}); see the run log"


def exit_reason(returncode: int | None) -> str:
    """Why a compute process that wrote no report ended (always transient)."""
    if returncode is not None and returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        return f"the compute process was killed ({name})"
    return f"the compute process exited with {returncode}"
