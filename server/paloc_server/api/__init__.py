"""The HTTP API: ``deps`` (what a route depends on: session, current user, storage,
settings) and ``routes`` (one module per resource)."""
