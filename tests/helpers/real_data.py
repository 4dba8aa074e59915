"""The real recordings beside the checkout (``shared/real``): Ouster's test data (BSD-3).

A fresh clone without ``shared/`` skips the tests that need them, with the reason; CI always
has it, so there a missing folder fails instead of hiding the tests.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "real" / "ouster-sdk-samples"
PCAP = REAL / "OS-1-128_v2.3.0_1024x10_lb_n3.pcap"
JSON = REAL / "OS-1-128_v2.3.0_1024x10.json"
MAP = REAL / "OS-1-128_v2.3.0_1024x10_lb_n3_map-000.ply"


def require_real() -> Path:
    """The sample folder; skips the test (fails it under CI) when it is absent."""
    if not (PCAP.is_file() and JSON.is_file() and MAP.is_file()):
        if os.environ.get("CI"):
            pytest.fail(f"{REAL} is missing: CI always has shared/real/ouster-sdk-samples")
        pytest.skip(f"the real Ouster sample is not here ({REAL} is absent)")
    return REAL
