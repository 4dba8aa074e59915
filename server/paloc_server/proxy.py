"""Forwarded headers from a trusted reverse proxy: ``X-Forwarded-Proto``, ``-For`` and
``-Host``.

Behind nginx or Traefik the API sees the proxy's address, ``http`` and an internal host name,
so absolute URLs it generates (tus ``Location`` headers) would point at the container. uvicorn
handles Proto and For but not Host; this middleware adds Host and applies all three from the
app itself, trusting only ``PALOC_FORWARDED_ALLOW_IPS`` (default: no peer, not even loopback),
so the trust rule is the same however the app is served (``paloc serve`` turns uvicorn's own
handling off).
"""

from __future__ import annotations

from uvicorn._types import ASGI3Application, ASGIReceiveCallable, ASGISendCallable, Scope
from uvicorn.middleware.proxy_headers import ProxyHeadersMiddleware


class ForwardedHeadersMiddleware:
    """Rewrite Host from ``X-Forwarded-Host``, then scheme and client as uvicorn does."""

    def __init__(self, app: ASGI3Application, trusted_hosts: str = "") -> None:
        # none by default: a forwarded address from a peer nobody named would let any local
        # process (or a proxy that passes the header on) pick the address sign-in limits count
        hosts = [h.strip() for h in trusted_hosts.split(",") if h.strip()]
        self.inner = ProxyHeadersMiddleware(app, hosts if hosts != ["*"] else "*")

    async def __call__(
        self, scope: Scope, receive: ASGIReceiveCallable, send: ASGISendCallable
    ) -> None:
        if scope["type"] in ("http", "websocket"):
            client = scope.get("client")
            if (client[0] if client else None) in self.inner.trusted_hosts:
                _apply_forwarded_host(scope)
        await self.inner(scope, receive, send)


def _apply_forwarded_host(scope: Scope) -> None:
    """In place, as uvicorn's middleware does, so the server's access log sees it too."""
    headers = scope["headers"]
    forwarded = next((value for name, value in headers if name == b"x-forwarded-host"), None)
    host = forwarded.split(b",")[0].strip() if forwarded else b""  # the client's request
    if host:
        scope["headers"] = [(b"host", host), *((n, v) for n, v in headers if n != b"host")]
