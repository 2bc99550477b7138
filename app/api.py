"""The FastAPI application factory: REST API under /api, the home page, offline API docs."""

from __future__ import annotations

import re
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException
from swagger_ui_bundle import swagger_ui_path

from quadcore import InputError
from quadcore.errors import UnsafeExport
from quadcore.sweep import Engine

from . import __version__, sweeps
from .resources import static_dir
from .routes import analyze, catalog, simulate, tune
from .routes import export as export_routes
from .routes import sweeps as sweep_routes
from .routes.body import BodyTooLarge
from .schemas import Info

QUERY_FIELDS = ("include", "output_rate", "format", "pieces", "encoding", "drones_per_radio", "ground", "allow_unsafe",
                "segment", "csv_rate", "room", "max_speed", "max_acceleration",
                "index", "max_saturation", "time_limit")  # fmt: skip


def input_error_response(exc: InputError) -> JSONResponse:
    where = "query" if exc.field.split(".")[0].split("[")[0] in QUERY_FIELDS else "body"
    loc = [where, *exc.field.split(".")]
    status = 413 if isinstance(exc, BodyTooLarge) else 422
    return JSONResponse(
        status_code=status,
        content={"detail": [{"loc": loc, "field": exc.field, "msg": exc.message, "type": "value_error"}]},
    )


def validation_error_response(exc: RequestValidationError) -> JSONResponse:
    """FastAPI's own checks (query parameters) in the same shape, naming the field."""
    detail = []
    for e in exc.errors():
        loc = [str(x) if not isinstance(x, int) else x for x in e.get("loc", ())]
        field = ".".join(str(x) for x in loc[1:]) or "request"
        detail.append({"loc": loc, "field": field, "msg": f"{field}: {e.get('msg', 'invalid')}", "type": str(e.get("type", "value_error"))})
    return JSONResponse(status_code=422, content={"detail": detail})


def create_app(*, designer_url: str | None = None, engine: Engine | None = None,
               sweep_seconds: float = sweeps.MAX_JOB_SECONDS, data_dir: str | None = None) -> FastAPI:  # fmt: skip
    """Build the app. ``designer_url`` is where the browser designer runs (for the home page);
    ``engine`` where sweeps run (None: an embedded Dask cluster, made on the first sweep);
    ``sweep_seconds`` the wall time of one sweep job; ``data_dir`` where sweep jobs are kept
    (None: in memory only)."""
    jobs = sweeps.Jobs(engine, time_limit=sweep_seconds, data_dir=data_dir)

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        yield
        jobs.shutdown()  # running sweeps stop, interrupted (kept in the data folder: resumable)

    app = FastAPI(
        lifespan=lifespan,
        title="formation-designer",
        version=__version__,
        description="Quadcopter formation flight after Hesselmar & Brodin (KTH 2015): simulate the linear "
        "and nonlinear model, analyse the pole-placement controller. SI units throughout.",
        docs_url=None,  # served below from the package's Swagger UI, not a CDN
    )
    app.state.designer_url = designer_url
    app.state.jobs = jobs

    @app.exception_handler(InputError)
    async def _input_error(request: Request, exc: InputError) -> JSONResponse:
        return input_error_response(exc)

    @app.exception_handler(UnsafeExport)
    async def _unsafe(request: Request, exc: UnsafeExport) -> JSONResponse:
        return JSONResponse(status_code=409, content={"detail": str(exc), "reasons": exc.reasons, "ground": exc.added})

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> Response:
        if exc.status_code == 405:  # Allow: every method of the path (Starlette names only the first route's)
            methods = sorted({m.upper() for template, ops in app.openapi()["paths"].items()
                              if re.fullmatch(re.sub(r"\{[^}/]+\}", "[^/]+", template), request.url.path) for m in ops})  # fmt: skip
            return JSONResponse({"detail": "Method Not Allowed"}, status_code=405, headers={"Allow": ", ".join(methods)})
        return await http_exception_handler(request, exc)

    @app.exception_handler(RequestValidationError)
    async def _validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        return validation_error_response(exc)

    app.include_router(simulate.router)
    app.include_router(analyze.router)
    app.include_router(catalog.router)
    app.include_router(tune.router)
    app.include_router(sweep_routes.router)
    app.include_router(export_routes.router)

    @app.get("/api/info", tags=["catalog"], summary="Where the designer runs", response_model=Info)
    def info() -> dict:
        return {"designer_url": app.state.designer_url, "docs": "/docs", "catalog": "/api/catalog", "version": __version__}

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url="/openapi.json",
            title="formation-designer API",
            swagger_js_url="/docs-assets/swagger-ui-bundle.js",
            swagger_css_url="/docs-assets/swagger-ui.css",
            swagger_favicon_url="/static/favicon.svg",
        )

    @app.get("/", include_in_schema=False)
    def home() -> FileResponse:
        return FileResponse(static_dir() / "index.html")

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> FileResponse:
        return FileResponse(static_dir() / "favicon.svg", media_type="image/svg+xml")

    app.mount("/static", StaticFiles(directory=static_dir()), name="static")
    app.mount("/docs-assets", StaticFiles(directory=str(swagger_ui_path)), name="docs-assets")
    return app
