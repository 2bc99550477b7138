"""POST /api/tune: the fastest safe speed of a design's pole pattern."""

from __future__ import annotations

import time
from typing import Any

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool

from .. import runs
from ..schemas import ERRORS, TuneOut, scenario_body
from .body import read_scenario

router = APIRouter(prefix="/api", tags=["tune"])


@router.post("/tune", summary="Find the fastest safe design", response_model=TuneOut, responses=ERRORS,
             openapi_extra={"requestBody": scenario_body()})  # fmt: skip
async def tune(
    request: Request,
    max_saturation: float = Query(0.05, ge=0.0, le=1.0, description="largest allowed share of the time a rotor saturates"),
    time_limit: float = Query(5.0, ge=0.1, le=runs.MAX_TUNE_SECONDS, description="s, wall time of the search"),
) -> dict[str, Any]:
    """Scale every pole together (``controller.pole_scale``; LQR weights scaled to match) and
    find the largest scale whose nonlinear flight does not diverge, stays within the tilt limit
    and the safety distance and saturates at most ``max_saturation`` of the time. ``binding``:
    what breaks 5 % faster (``beyond``); ``scenario``: the design at the answer.

    ``time_limit`` counts any wait for a run slot or, on a first start, for the simulator's
    compile (the answer says so); no trial starts past it (a search stopped early answers
    ``converged`` false and says so)."""
    sc = await read_scenario(request)
    since = time.perf_counter()  # (the wait for a slot counts against the time limit)
    async with runs.api_gate(request.app):
        result = await run_in_threadpool(runs.tune, sc, max_saturation=max_saturation, time_limit=time_limit, since=since)
    return runs.tune_dict(result)
