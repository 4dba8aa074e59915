"""``paloc serve``: API, web UI and one embedded worker on localhost, in one command.

The worker is supervised (``paloc_server.jobs.supervisor``): restarted with back-off when it dies
or stops making progress (SIGSTOP, a hang), and it stops when serve dies, even by SIGKILL.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path
from typing import Annotated

import typer

log = logging.getLogger("paloc.serve")  # in the configured format (PALOC_LOG_FORMAT)
GRACEFUL_SHUTDOWN_S = 10  # open event streams are closed after this on SIGTERM


def serve(
    host: Annotated[str | None, typer.Option("--host", help="PALOC_HOST")] = None,
    port: Annotated[int | None, typer.Option("--port", help="PALOC_PORT")] = None,
    data_dir: Annotated[
        Path,
        typer.Option("--data-dir", envvar="PALOC_DATA_DIR", help="database, queue and storage"),
    ] = Path("data/server"),
    workers: Annotated[int, typer.Option("--workers", help="embedded worker slots (0: none)")] = 1,
    demo: Annotated[bool, typer.Option("--demo", help="with a processed demo sequence")] = False,
    demo_dir: Annotated[Path, typer.Option("--demo-dir")] = Path("data/demo"),
) -> None:
    """Serve the REST API (and web UI) and process runs with an embedded worker."""
    os.environ["PALOC_DATA_DIR"] = str(data_dir.resolve())
    import uvicorn

    from paloc_server.core.config import get_settings
    from paloc_server.core.db import make_engine, make_sessionmaker, migrate
    from paloc_server.core.logs import configure_logging
    from paloc_server.core.storage import Storage

    settings = get_settings()
    configure_logging(settings)
    host = host or settings.host
    port = port or settings.port
    engine = make_engine(settings)
    migrate(engine, settings)
    worker = None
    if workers > 0:
        from paloc_server.jobs.supervisor import (
            WorkerSupervisor,
            hand_back_runs,
            stuck_after_s,
            worker_silence_s,
        )

        worker = WorkerSupervisor(
            [sys.executable, "-m", "paloc_server.cli", "worker", "--concurrency", str(workers)],
            os.environ.copy(),
            settings.worker_restart_max_seconds,
            hand_back_runs,
            silence=worker_silence_s,
            stuck_after_s=stuck_after_s(settings),
        )
        worker.start()
    try:
        if demo:
            from paloc_server.jobs.tasks import enqueue
            from paloc_server.services.demo import DEMO_PASSWORD, DEMO_USER, prepare_demo

            with make_sessionmaker(engine)() as db:
                run_id = prepare_demo(
                    db, Storage(settings.storage_path), demo_dir, settings.max_attempts
                )
            if run_id is not None:
                enqueue(run_id)
            log.info("demo: sign in as %s / %s", DEMO_USER, DEMO_PASSWORD)
        engine.dispose()
        log.info("serving on http://%s:%s (data in %s)", host, port, data_dir)
        # forwarded headers are applied by the app (paloc_server.proxy, one trust rule);
        # logging was configured above, so uvicorn must not install its own
        uvicorn.run(
            "paloc_server.app:create_app",
            factory=True,
            host=host,
            port=port,
            proxy_headers=False,
            log_config=None,
            log_level=settings.log_level,
            timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S,
        )
    finally:
        if worker is not None:  # immediate stop; an interrupted run is handed back
            worker.stop()
