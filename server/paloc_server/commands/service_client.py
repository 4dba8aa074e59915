"""How ``paloc submit`` and ``paloc score`` talk to the service: a checked client, and every
failure (HTTP error, unreachable server, timeout, unreadable file) as one line on stderr and
exit status 1, never a traceback."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

import typer

from paloc.errors import ConfigError

if TYPE_CHECKING:
    from paloc_server.client import Client


def open_client(server: str, token: str) -> Client:
    """A client for ``server``; a missing token or a server that is not a URL is a
    ``ConfigError`` naming the option."""
    import httpx

    from paloc_server.client import Client

    if not token.strip():
        raise ConfigError("--token", "no API token (give --token or set PALOC_TOKEN)")
    try:
        url = httpx.URL(server)
    except httpx.InvalidURL as error:
        raise ConfigError("--server", f"not a URL: {server!r} ({error})") from None
    if url.scheme not in ("http", "https") or not url.host:
        raise ConfigError("--server", f"not an http(s) URL: {server!r}")
    return Client(server, token.strip())


def fail(message: str) -> None:
    typer.echo(f"error: {message}", err=True)
    sys.exit(1)


@contextmanager
def one_line_errors(server: str) -> Iterator[None]:
    import httpx

    from paloc_server.client import ServiceError

    try:
        yield
    except ServiceError as error:
        fail(str(error))
    except httpx.TimeoutException:
        fail(f"{server} did not answer in time")
    except httpx.TransportError as error:
        fail(f"cannot reach {server} ({error or type(error).__name__})")
    except httpx.HTTPError as error:
        fail(f"request to {server} failed ({error})")
    except OSError as error:
        fail(f"{error.filename or 'file'}: {error.strerror or error}")
