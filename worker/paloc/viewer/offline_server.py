"""A throwaway viser server for building a scene that is only serialized, never browsed.

viser records scenes through a running server; this one listens on an ephemeral loopback
port for the few hundred milliseconds it exists, and its console banner (printed even with
``verbose=False``) is swallowed so that it cannot be mistaken for a URL to open.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Iterator


@contextlib.contextmanager
def offline_server() -> Iterator:
    import viser

    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        yield server
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
