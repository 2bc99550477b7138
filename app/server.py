"""The FastAPI application factory: REST API under /api, the home page from static/."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles

from quadcore import InputError

from .examples import STATIC_DIR
from .routes import analyze, catalog, simulate


def input_error_response(exc: InputError) -> JSONResponse:
    loc = ["body", *exc.field.split(".")] if exc.field not in ("include", "output_rate") else ["query", exc.field]
    return JSONResponse(
        status_code=422,
        content={"detail": [{"loc": loc, "field": exc.field, "msg": exc.message, "type": "value_error"}]},
    )


def create_app(*, designer_url: str | None = None) -> FastAPI:
    """Build the app. ``designer_url`` is where the browser designer runs (for the home page)."""
    app = FastAPI(
        title="formation-designer",
        version="0.1.0",
        description="Quadcopter formation flight after Hesselmar & Brodin (KTH 2015): simulate the linear "
        "and nonlinear model, analyse the pole-placement controller. SI units throughout.",
    )
    app.state.designer_url = designer_url

    @app.exception_handler(InputError)
    async def _input_error(request: Request, exc: InputError) -> JSONResponse:
        return input_error_response(exc)

    app.include_router(simulate.router)
    app.include_router(analyze.router)
    app.include_router(catalog.router)

    @app.get("/api/info", tags=["catalog"], summary="Where the designer runs")
    def info() -> dict:
        return {"designer_url": app.state.designer_url, "docs": "/docs", "catalog": "/api/catalog"}

    @app.get("/", include_in_schema=False)
    def home() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html")

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    return app
