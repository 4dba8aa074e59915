"""The FastAPI application: ``/healthz``, ``/readyz``, ``/api/v1/*``, ``/openapi.json``, and
the web UI from the package's ``web/`` at ``/``. Start with ``paloc serve`` or
``uvicorn --factory paloc_server.app:create_app``.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import AsyncIterator, Callable
from contextlib import AbstractAsyncContextManager, asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import APIRouter, Depends, FastAPI, HTTPException
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from paloc import __version__
from paloc_server.api import errors
from paloc_server.api.deps import current_user
from paloc_server.api.routes import (
    evaluations,
    events,
    presets,
    resources,
    runs,
    submissions,
    suites,
    uploads,
    users,
    viewer,
)
from paloc_server.bootstrap import ensure_admin
from paloc_server.core.config import Settings, get_settings
from paloc_server.core.db import make_engine, make_sessionmaker, migrate
from paloc_server.core.storage import Storage
from paloc_server.proxy import ForwardedHeadersMiddleware
from paloc_server.services.run_quality import backfill as backfill_quality
from paloc_server.sign_in import SignInGuard

log = logging.getLogger("paloc_server")
WEB_DIR = Path(__file__).resolve().parent / "web"  # package data: an installed wheel serves it


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    app = FastAPI(
        title="PALoc-GT",
        version=__version__,
        lifespan=_lifespan(settings),
        description="Ground-truth trajectories from prior maps, and SLAM scoring.",
    )
    _attach_state(app, settings)
    errors.install(app)
    _add_middleware(app, settings)
    _add_health_routes(app, settings)
    app.include_router(_api_router())
    viewer.install(app)  # /viewer/ (viser's client) and signed /scenes/ links
    _mount_web(app, settings)
    return app


def _lifespan(settings: Settings) -> Callable[[FastAPI], AbstractAsyncContextManager[None]]:
    """At start: migrate, ensure the admin, backfill verdicts, start the API's reaper; at
    the end: stop it and close the database."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        from paloc_server.jobs.context import JobContext
        from paloc_server.jobs.reaper import start_reaper

        migrate(app.state.engine, settings)
        ensure_admin(app.state.sessionmaker, settings)
        backfill_quality(app.state.sessionmaker, app.state.storage)
        stop = threading.Event()  # the API reaps too: runs recover with no worker left
        start_reaper(
            stop, JobContext(settings, app.state.engine, app.state.sessionmaker, app.state.storage)
        )
        yield
        stop.set()
        app.state.engine.dispose()

    return lifespan


def _attach_state(app: FastAPI, settings: Settings) -> None:
    """What the routes reach through ``request.app.state`` (``api.deps``)."""
    engine = make_engine(settings)
    app.state.settings = settings
    app.state.engine = engine
    app.state.sessionmaker = make_sessionmaker(engine)
    app.state.storage = Storage(settings.storage_path)
    app.state.sign_in_guard = SignInGuard(settings)


def _add_middleware(app: FastAPI, settings: Settings) -> None:
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["*"],
            allow_headers=["*"],
            expose_headers=[
                "Location",
                "Upload-Offset",
                "Upload-Length",
                "Tus-Resumable",
                "X-Sha256",
            ],
        )
    # added last, so outermost: it sees the proxy's own address, before any rewrite
    app.add_middleware(ForwardedHeadersMiddleware, trusted_hosts=settings.forwarded_allow_ips)


def _add_health_routes(app: FastAPI, settings: Settings) -> None:
    """``/healthz`` and ``/readyz``, without auth: for load balancers and orchestrators."""

    def readiness() -> dict[str, Any]:
        """Live workers and the queue, from the database; the problem if it cannot answer."""
        from sqlalchemy.exc import SQLAlchemyError

        from paloc_server.jobs.registry import readiness as worker_readiness

        try:
            with app.state.sessionmaker() as db:
                return worker_readiness(db, settings.reaper_seconds)
        except SQLAlchemyError as error:
            log.warning("health check: database unreachable: %s", error)
            return {"workers": 0, "problem": "database unreachable"}

    @app.get(
        "/healthz", tags=["health"], summary="Liveness, and whether workers are alive (no auth)"
    )
    def healthz() -> dict[str, Any]:
        """200 while the API answers; ``status`` is ``degraded`` when no worker is alive (or
        the database does not answer)."""
        state = readiness()
        return {"status": "ok" if state["workers"] else "degraded", "version": __version__, **state}

    @app.get(
        "/readyz",
        tags=["health"],
        summary="Readiness: a worker is alive to compute runs (no auth)",
        responses={503: {"description": "no worker is alive, or the database does not answer"}},
    )
    def readyz() -> JSONResponse:
        state = readiness()
        ready = state["workers"] > 0
        return JSONResponse(
            {"status": "ready" if ready else state.get("problem", "no worker alive"), **state},
            status_code=200 if ready else 503,
        )


def _api_router() -> APIRouter:
    """``/api/v1``: sign-in and the event stream (their own auth), every other route behind
    ``current_user``, and a JSON 404 for any other path under it."""
    api = APIRouter(prefix="/api/v1")
    api.include_router(users.public)
    api.include_router(events.router)  # ?token= auth (EventSource); before /runs/{ident}
    protected = APIRouter(dependencies=[Depends(current_user)])
    for router in (
        users.router,
        uploads.router,
        resources.sequences,
        resources.maps,
        presets.router,
        runs.router,
        evaluations.router,
        suites.router,
        submissions.router,
        viewer.router,
    ):
        protected.include_router(router)
    api.include_router(protected)

    @api.api_route(
        "/{path:path}", methods=["GET", "POST", "PUT", "PATCH", "DELETE"], include_in_schema=False
    )
    def unknown(path: str) -> None:
        raise HTTPException(404, f"no such endpoint: /api/v1/{path}")

    return api


def _mount_web(app: FastAPI, settings: Settings) -> None:
    """The web UI at ``/``, when its ``index.html`` is there (mounted last: it matches every
    path the routes above did not)."""
    web = settings.web_dir or WEB_DIR
    if (web / "index.html").exists():
        app.mount("/", StaticFiles(directory=web, html=True), name="web")
