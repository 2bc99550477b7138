"""/api/sweeps: design sweeps as background jobs (202 + id; poll; DELETE cancels)."""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse, Response

from quadcore.sweep import COLUMNS, Sweep

from .. import sweeps
from ..resources import scenario_files
from ..schemas import ERRORS, ErrorResponse, SweepJobOut
from .body import read_json

router = APIRouter(prefix="/api", tags=["sweeps"])

NOT_FOUND: dict[int | str, dict[str, Any]] = {404: {
    "model": ErrorResponse, "description": "no such job (finished jobs are kept while the server runs, the oldest dropped first)"}}
CONFLICT: dict[int | str, dict[str, Any]] = {409: {
    "model": ErrorResponse, "description": "the job has not finished: CSV and Parquet come when it has"}}
BUSY: dict[int | str, dict[str, Any]] = {429: {"model": ErrorResponse, "description": f"{sweeps.MAX_ACTIVE_JOBS} sweeps are running already"}}


def _error(status: int, field: str, msg: str) -> JSONResponse:
    return JSONResponse(status_code=status, content={"detail": [{"loc": ["path", field], "field": field, "msg": msg, "type": "value_error"}]})


def _jobs(request: Request) -> sweeps.Jobs:
    return request.app.state.jobs


def _body() -> dict[str, Any]:
    example = {"base": {"n_drones": 3}, "vary": [{"path": "formation.spacing", "min": 0.3, "max": 1.5, "count": 5},
                                                 {"path": "controller.pole_scale", "values": [0.5, 1, 2]}]}  # fmt: skip
    schema = Sweep.schema()
    schema["properties"]["base"] = {"anyOf": [schema["properties"]["base"], {"type": "string", "enum": sorted(scenario_files()),
                                    "description": "a shipped scenario's name (GET /api/scenarios)"}]}  # fmt: skip
    return {"required": True, "content": {"application/json": {"schema": schema, "example": example}}}


@router.post("/sweeps", status_code=202, summary="Start a design sweep", response_model=SweepJobOut,
             responses={**ERRORS, **BUSY}, openapi_extra={"requestBody": _body()})  # fmt: skip
async def start(request: Request) -> Any:
    """Fly every design of the sweep in the background (Dask: embedded, or the cluster ``serve
    --scheduler`` names). Answers at once with the job; poll ``GET /api/sweeps/{id}``. Bounded:
    at most 100,000 designs, a drone-sample budget, a few jobs at once and a wall time per job
    (``/api/catalog`` → ``sweeps``). A server with a data folder (``serve --data-dir``, by
    default ``~/.local/share/formation-designer``) keeps each job and its rows there as they
    finish: after a restart (or a crash) a job that was running is ``interrupted`` with every row
    it had, and ``POST /api/sweeps/{id}/resume`` flies the rest."""
    sweep = sweeps.parse(await read_json(request, "sweep"))
    try:
        job = _jobs(request).submit(sweep)
    except sweeps.Busy as exc:
        return _error(429, "sweep", str(exc))
    return job.state()


@router.get("/sweeps", summary="The sweep jobs", response_model=list[SweepJobOut])
def list_jobs(request: Request) -> list[dict[str, Any]]:
    return [j.state() for j in _jobs(request).list()]


@router.get("/sweeps/{job_id}", summary="A sweep's progress and table", response_model=SweepJobOut,
            responses={**NOT_FOUND, **CONFLICT, 200: {"content": {"text/csv": {}, "application/vnd.apache.parquet": {}}}})  # fmt: skip
def get(request: Request, job_id: str,
        format: Literal["json", "csv", "parquet"] = Query("json", description="json: progress, and the rows once finished; "
                                                                               "csv, parquet: the table (once finished)")) -> Any:  # fmt: skip
    """Progress while it runs; once finished the table, one row per design: the varied fields,
    then ``""" + ", ".join(COLUMNS) + """``."""
    try:
        job = _jobs(request).get(job_id)
    except KeyError:
        return _error(404, "job_id", f"no sweep job {job_id!r}")
    table = job.table
    if format == "json":
        return job.state(rows=True)
    if table is None:
        return _error(409, "format", f"the job is {job.status} ({job.done} of {job.total} designs): {format} comes when it has finished")
    name = f"sweep-{job.id}"
    if format == "csv":
        return Response(table.to_csv(), media_type="text/csv", headers={"Content-Disposition": f'attachment; filename="{name}.csv"'})
    return Response(table.to_parquet(), media_type="application/vnd.apache.parquet",
                    headers={"Content-Disposition": f'attachment; filename="{name}.parquet"'})  # fmt: skip


@router.post("/sweeps/{job_id}/resume", status_code=202, summary="Resume an interrupted or timed-out sweep", response_model=SweepJobOut,
             responses={**NOT_FOUND, **BUSY, 409: {"model": ErrorResponse, "description": "the job is not interrupted or timed_out"}})  # fmt: skip
def resume(request: Request, job_id: str) -> Any:
    """Fly the designs the job has not flown (its rows are kept), in the background as a new
    job is; poll ``GET /api/sweeps/{id}``."""
    try:
        job = _jobs(request).resume(job_id)
    except KeyError:
        return _error(404, "job_id", f"no sweep job {job_id!r}")
    except sweeps.Busy as exc:
        return _error(429, "sweep", str(exc))
    except sweeps.NotResumable as exc:
        return _error(409, "job_id", str(exc))
    return JSONResponse(status_code=202, content=job.state())


@router.delete("/sweeps/{job_id}", summary="Cancel a sweep", response_model=SweepJobOut, responses=NOT_FOUND)
def cancel(request: Request, job_id: str) -> Any:
    """A running job stops (blocks not started are dropped) and the job is forgotten: this answer
    is its last state, with the rows done (``status: cancelled``; a finished job's own status)."""
    try:
        job = _jobs(request).cancel(job_id)
    except KeyError:
        return _error(404, "job_id", f"no sweep job {job_id!r}")
    return job.state(rows=True)
