"""GET /api/catalog, /api/health and the thesis scenarios: what a client needs to build a form."""

from __future__ import annotations

import dataclasses
from typing import Any

from fastapi import APIRouter, HTTPException

from quadcore import SHAPES, START_KINDS, TRACKS, Limits, Model, QuadParams, Scenario
from quadcore.controller import CHAINS, DEFAULT_POLES
from quadcore.formations import MAX_DRONES
from quadcore.params import PARAM_UNITS
from quadcore.scenario import MAX_DURATION, MAX_SAMPLE_RATE
from quadcore.tracks import track_parameters

from .. import service
from ..examples import DEFAULT_EXAMPLE, load_example, scenario_files

router = APIRouter(prefix="/api", tags=["catalog"])


def catalog() -> dict[str, Any]:
    params = QuadParams()
    return {
        "n_drones": {"min": 1, "max": MAX_DRONES, "default": 3},
        "tracks": {
            kind: {"title": cls.title, "lateral_offset": cls.offset_meaning, "parameters": track_parameters(cls)}
            for kind, cls in TRACKS.items()
        },
        "formations": {
            "shapes": {name: desc for name, (_, desc) in SHAPES.items()},
            "parameters": {
                "spacing": {"default": 0.6, "unit": "m", "min": -50, "max": 50, "description": "Δχ, lateral step per rank"},
                "lag": {"default": 0.5, "unit": "s", "min": 0, "max": 60, "description": "Δt, time lag per rank"},
                "height_step": {"default": 0.3, "unit": "m", "min": -50, "max": 50, "description": "Δh per rank (heights)"},
                "offsets": {"unit": "[m, s, m]", "description": "custom: one [Δχ, Δt, Δh] per drone"},
            },
        },
        "models": [m.value for m in Model],
        "start_kinds": START_KINDS,
        "controller": {
            "chains": CHAINS,
            "default_poles": {k: [p.real for p in v] for k, v in DEFAULT_POLES.items()},
            "pole_rule": "real part < 0, |re|, |im| ≤ 200 rad/s, complex poles with their conjugates; "
            "a pole is a number or [re, im]",
            "cone_angle": {"default": 45, "unit": "deg", "min_exclusive": 0, "max_exclusive": 90},
        },
        "duration": {"default": 30, "unit": "s", "min_exclusive": 0, "max": MAX_DURATION},
        "sample_rate": {"default": 100, "unit": "Hz", "min_exclusive": 0, "max": MAX_SAMPLE_RATE},
        "params": {f.name: {"default": getattr(params, f.name), "unit": PARAM_UNITS[f.name]} for f in dataclasses.fields(params)},
        "limits": {f.name: getattr(Limits(), f.name) for f in dataclasses.fields(Limits)},
        "budget": service.Budget().to_dict(),
        "default_scenario": DEFAULT_EXAMPLE or Scenario().to_dict(),
        "scenarios": sorted(scenario_files()),
    }


@router.get("/catalog", summary="Tracks, formations, models, start kinds, ranges and defaults")
def get_catalog() -> dict[str, Any]:
    return catalog()


@router.get("/health", summary="Liveness")
def health() -> dict[str, str]:
    return {"status": "ok"}


@router.get("/scenarios", summary="The thesis scenario files")
def list_scenarios() -> dict[str, Any]:
    return {name: load_example(name).get("description", "") for name in scenario_files()}


@router.get("/scenarios/{name}", summary="One thesis scenario, ready to POST to /api/simulate")
def get_scenario(name: str) -> dict[str, Any]:
    if name not in scenario_files():
        raise HTTPException(404, f"no scenario {name!r}; available: {sorted(scenario_files())}")
    return load_example(name)
