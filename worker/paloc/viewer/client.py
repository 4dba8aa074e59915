"""Where viser's prebuilt web client lives, so a web service can serve it as static files.

The viser wheel ships the whole client as one self-contained ``client/build/index.html`` (JS,
CSS and assets inlined); opened as ``index.html?playbackPath=<url of a .viser file>`` it plays
a recording without any viser server.
"""

from __future__ import annotations

from pathlib import Path

from paloc.errors import PalocError


def client_dir() -> Path:
    """Directory holding viser's ``index.html``; PalocError if the install lacks it."""
    import viser

    build = Path(viser.__file__).resolve().parent / "client" / "build"
    if not (build / "index.html").is_file():
        raise PalocError(
            f"{build}: viser's prebuilt client (index.html) is missing; reinstall viser from "
            "a wheel (an editable viser install builds the client with node instead)"
        )
    return build


def playback_url(client_url: str, recording_url: str) -> str:
    """URL of the client page that plays ``recording_url`` (relative to the page or absolute)."""
    from urllib.parse import quote

    return f"{client_url.rstrip('/')}/index.html?playbackPath={quote(recording_url, safe='/:')}"
