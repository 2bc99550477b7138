"""POST /api/simulate: fly a scenario, return trajectories and metrics as JSON or CSV."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Body, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

from quadcore import InputError

from .. import service
from ..examples import DEFAULT_EXAMPLE
from ..serialize import INCLUDES, OutputOptions, flight_csv, flight_payload, to_json_bytes

router = APIRouter(prefix="/api", tags=["simulate"])


def _options(sc, include: str, output_rate: float | None) -> OutputOptions:
    chosen = frozenset(x.strip() for x in include.split(",") if x.strip())
    unknown = chosen - set(INCLUDES)
    if unknown:
        raise InputError("include", f"unknown {sorted(unknown)}; allowed: {list(INCLUDES)}")
    stride = 1
    if output_rate is not None:
        if not (0 < output_rate <= sc.sample_rate):
            raise InputError("output_rate", f"must be in (0, sample_rate = {sc.sample_rate:g}] Hz, got {output_rate}")
        stride = max(1, round(sc.sample_rate / output_rate))
    return OutputOptions(include=chosen, stride=stride)


@router.post(
    "/simulate",
    summary="Simulate a scenario",
    response_description="status, warnings, t, positions, references, attitudes, tracking_error, metrics",
    responses={200: {"content": {"application/json": {}, "text/csv": {}}}, 422: {"description": "invalid scenario"}},
)
async def simulate(
    request: Request,
    scenario: dict[str, Any] = Body(..., examples=[DEFAULT_EXAMPLE]),
    include: str = Query("", description=f"comma-separated extras: {', '.join(INCLUDES)}"),
    output_rate: float | None = Query(None, description="thin the output to this rate (Hz) ≤ sample_rate"),
    format: str = Query("json", pattern="^(json|csv)$", description="json or csv (or send Accept: text/csv)"),
) -> Response:
    """Fly the scenario. Arrays are n_times × n_drones × 3 (m); a diverged flight has
    ``status: "diverged"`` and data up to the divergence; numbers are never NaN."""
    sc = service.parse_scenario(scenario)
    opts = _options(sc, include, output_rate)
    service.check_budget(sc, include=opts.include, stride=opts.stride)
    flight = await run_in_threadpool(service.fly, sc, include=opts.include)
    want_csv = format == "csv" or "text/csv" in request.headers.get("accept", "")
    if want_csv:
        text = await run_in_threadpool(flight_csv, flight, opts)
        return Response(text, media_type="text/csv", headers={"Content-Disposition": "attachment; filename=flight.csv"})
    body = await run_in_threadpool(lambda: to_json_bytes(flight_payload(flight, opts)))
    return Response(body, media_type="application/json")
