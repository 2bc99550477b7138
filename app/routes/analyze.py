"""POST /api/analyze: the linear design of a scenario, without simulating."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from ..analysis import analysis_dict
from ..schemas import ERRORS, AnalysisOut, scenario_body
from .body import read_scenario

router = APIRouter(prefix="/api", tags=["analyze"])


@router.post("/analyze", summary="Analyse the controller design", response_model=AnalysisOut,
             responses=ERRORS, openapi_extra={"requestBody": scenario_body()})  # fmt: skip
async def analyze(request: Request) -> dict[str, Any]:
    """A, B, C at hover, controllability and observability ranks, gains per chain, K,
    closed-loop eigenvalues as [re, im], the cone check and per-chain 2 % settling times (s)."""
    return analysis_dict(await read_scenario(request))
