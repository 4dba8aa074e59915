"""Every error leaves the API as JSON ``{"detail": ...}`` with a 4xx status.

Input problems found by the engine or readers (``PalocError``) are 422; a bug is still a 500
with a JSON body, logged with its traceback.
"""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from paloc.errors import PalocError
from paloc_server.benchmark.quota import QuotaError
from paloc_server.crud import ConflictError, ForbiddenError, NotFoundError
from paloc_server.services.inspect_upload import RejectedError
from paloc_server.services.uploads import TUS_VERSION, TusError

log = logging.getLogger("paloc_server")


def install(app: FastAPI) -> None:
    def handler(status: int, headers: dict[str, str] | None = None):  # type: ignore[no-untyped-def]
        async def respond(_request: Request, error: Exception) -> JSONResponse:
            return JSONResponse({"detail": str(error)}, status_code=status, headers=headers)

        return respond

    app.add_exception_handler(NotFoundError, handler(404))
    app.add_exception_handler(ForbiddenError, handler(403))
    app.add_exception_handler(ConflictError, handler(409))
    app.add_exception_handler(PalocError, handler(422))
    app.add_exception_handler(RejectedError, handler(422))

    async def quota(_request: Request, error: Exception) -> JSONResponse:
        assert isinstance(error, QuotaError)
        return JSONResponse(
            {"detail": str(error)},
            status_code=429,
            headers={"Retry-After": str(error.retry_after)},
        )

    app.add_exception_handler(QuotaError, quota)

    async def tus_error(_request: Request, error: Exception) -> JSONResponse:
        assert isinstance(error, TusError)
        return JSONResponse(
            {"detail": str(error)}, status_code=error.status, headers={"Tus-Resumable": TUS_VERSION}
        )

    async def not_found(request: Request, error: Exception) -> JSONResponse:
        assert isinstance(error, StarletteHTTPException)
        return JSONResponse(
            {"detail": error.detail},
            status_code=error.status_code,
            headers=getattr(error, "headers", None),
        )

    async def bug(request: Request, error: Exception) -> JSONResponse:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return JSONResponse({"detail": f"internal error: {type(error).__name__}"}, status_code=500)

    async def invalid(_request: Request, error: Exception) -> JSONResponse:
        """Like FastAPI's default, but without echoing the input, which may not even be
        valid UTF-8 (the default handler then fails with a 500)."""
        assert isinstance(error, RequestValidationError)
        problems = [
            {
                "loc": [str(p) for p in e.get("loc", ())],
                "msg": str(e.get("msg", "")),
                "type": str(e.get("type", "")),
            }
            for e in error.errors()
        ]
        summary = "; ".join(f"{'.'.join(p['loc'])}: {p['msg']}" for p in problems[:5])
        return JSONResponse(
            {"detail": summary or "invalid request", "errors": problems}, status_code=422
        )

    app.add_exception_handler(RequestValidationError, invalid)
    app.add_exception_handler(TusError, tus_error)
    app.add_exception_handler(StarletteHTTPException, not_found)
    app.add_exception_handler(Exception, bug)
