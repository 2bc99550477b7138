"""POST /api/analyze: the linear design of a scenario, without simulating."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Body

from .. import service
from ..analysis import analysis_dict
from ..examples import DEFAULT_EXAMPLE

router = APIRouter(prefix="/api", tags=["analyze"])


@router.post("/analyze", summary="Analyse the controller design")
def analyze(scenario: dict[str, Any] = Body(..., examples=[DEFAULT_EXAMPLE])) -> dict[str, Any]:
    """A, B, C at hover, controllability and observability ranks, gains per chain, K,
    closed-loop eigenvalues as [re, im], the cone check and per-chain 2 % settling times (s)."""
    return analysis_dict(service.parse_scenario(scenario))
