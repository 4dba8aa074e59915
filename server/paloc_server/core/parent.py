"""Children that die with their parent: ``PR_SET_PDEATHSIG`` and a check that the parent is
still the one that started us (it may have died before the call took effect).

Used by the compute process (SIGKILL when its worker dies), the upload validation child
(``services.validate_child``) and the worker that ``paloc serve`` embeds (SIGTERM when serve
dies, so it hands its runs back first); in ``core`` because the jobs and the services both
start such children.
"""

from __future__ import annotations

import ctypes
import os
import signal

_PR_SET_PDEATHSIG = 1
PARENT_ENV = "PALOC_PARENT_PID"  # set by a supervising parent for the worker it starts


def die_with_parent(parent_pid: int, sig: signal.Signals = signal.SIGKILL) -> None:
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, sig)
    except OSError:
        pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(70)


def die_with_supervisor() -> None:
    """In a worker started by ``paloc serve``: stop (gracefully) when serve is gone."""
    parent = os.environ.pop(PARENT_ENV, None)
    if parent:
        die_with_parent(int(parent), signal.SIGTERM)
