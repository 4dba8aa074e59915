"""Stand-in upload validators for the validation-limit tests
(``PALOC_UPLOAD_VALIDATOR=helpers.validators:staged``), picked by the upload's file name:

- ``sleepy.*`` never finishes (the time limit must stop it);
- ``hungry.*`` allocates memory until it is refused (the memory limit must stop it);
- ``crashy.*`` dies of SIGSEGV, as a reader's native code might;
- ``gated.*`` writes ``<PALOC_TEST_GATE>.started``, then waits for ``<PALOC_TEST_GATE>.open``
  before validating for real, so a test can act while a validation is in progress;
- anything else is validated for real.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from typing import Any

from paloc_server.services.inspect_upload import inspect_file

CHUNK = 64 * 1024**2
SAFETY_CAP = 3 * 1024**3  # a broken limit fails the test instead of filling the machine


def staged(kind: str, path: Path, filename: str) -> dict[str, Any]:
    stem = Path(filename).stem
    if stem == "sleepy":
        while True:
            time.sleep(1)
    if stem == "hungry":
        held = []
        while len(held) * CHUNK < SAFETY_CAP:
            held.append(bytearray(CHUNK))  # zero-filled: the pages are really used
        return {"count": len(held)}
    if stem == "crashy":
        os.kill(os.getpid(), signal.SIGSEGV)
    if stem == "gated":
        gate = os.environ["PALOC_TEST_GATE"]
        Path(f"{gate}.started").write_text(str(os.getpid()))
        deadline = time.monotonic() + 60
        while not Path(f"{gate}.open").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
    return inspect_file(kind, path, filename)
