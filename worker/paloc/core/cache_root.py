"""Where the structures built once per input are kept on disk: the prior maps' (engine) and
the scanned worlds' meshes (simulator), under one root so that one setting moves or turns
off both."""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path | None:
    """``$PALOC_MAP_CACHE`` (``off`` disables it), else ``~/.cache/paloc/maps``."""
    value = os.environ.get("PALOC_MAP_CACHE", "")
    if value.lower() in ("off", "0", "none", "false"):
        return None
    return Path(value) if value else Path.home() / ".cache" / "paloc" / "maps"
