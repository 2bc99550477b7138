"""POST /api/simulate: fly a scenario, return trajectories and metrics as JSON, CSV or npz."""

from __future__ import annotations

import enum
import math

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

from quadcore import Scenario

from .. import runs
from ..outputs import EXTRAS, FORMATS, OutputOptions
from ..schemas import ERRORS, FlightOut, scenario_body
from .body import read_scenario

router = APIRouter(prefix="/api", tags=["simulate"])

_EXTRA = "|".join(EXTRAS)
INCLUDE_PATTERN = rf"^(({_EXTRA})(,({_EXTRA}))*)?$"
FormatName = enum.Enum("FormatName", {name: name for name in FORMATS}, type=str)  # type: ignore[misc]


def stride_for(sc: Scenario, output_rate: float | None) -> int:
    """Every how many samples to keep for ``output_rate`` Hz (at most the sample rate)."""
    if output_rate is None or output_rate >= sc.sample_rate:
        return 1
    ratio = sc.sample_rate / output_rate
    return sc.n_samples if not math.isfinite(ratio) or ratio >= sc.n_samples else max(1, round(ratio))


def _chosen_format(request: Request, format: FormatName | None) -> str:
    if format is not None:
        return str(format.value)
    accept = request.headers.get("accept", "")
    for f in FORMATS.values():
        if f.name != "json" and f.media_type in accept:
            return f.name
    return "json"


@router.post(
    "/simulate",
    summary="Simulate a scenario",
    response_model=FlightOut,
    responses={
        200: {
            "description": "the flight: JSON (FlightOut), CSV (one row per time and drone) or npz (numpy archive)",
            "content": {f.media_type: {} for f in FORMATS.values() if f.name != "json"},
        },
        **ERRORS,
    },
    openapi_extra={"requestBody": scenario_body()},
)
async def simulate(
    request: Request,
    include: str = Query("", pattern=INCLUDE_PATTERN, description=f"comma-separated extras: {', '.join(EXTRAS)}"),
    output_rate: float | None = Query(None, gt=0, description="thin the output to this rate (Hz); at or above the sample rate: every sample"),
    format: FormatName | None = Query(None, description="json (default), csv or npz; or send Accept: text/csv / application/x-npz"),
) -> Response:
    """Fly the scenario. Arrays are n_times × n_drones × 3 (m); a diverged flight has
    ``status: "diverged"`` and data up to the divergence; numbers are never NaN."""
    sc = await read_scenario(request)
    opts = OutputOptions.parse(include, stride=stride_for(sc, output_rate))
    runs.check_budget(sc, opts)
    fmt = FORMATS[_chosen_format(request, format)]
    async with runs.api_gate(request.app):  # the flight and its answer's bytes: at most MAX_CONCURRENT_RUNS at once
        flight = await run_in_threadpool(runs.fly, sc, opts)
        body = await run_in_threadpool(fmt.write, flight, opts)
        del flight
    headers = {} if fmt.name == "json" else {"Content-Disposition": f"attachment; filename=flight{fmt.suffix}"}
    return Response(body, media_type=fmt.media_type, headers=headers)
