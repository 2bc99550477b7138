"""GET /api/catalog, /api/health and the thesis scenarios: what a client needs to build a form."""

from __future__ import annotations

import enum
from typing import Any

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from quadcore import SHAPES, START_KINDS, Scenario, crazyflie
from quadcore.controller import (
    CHAINS,
    DEFAULT_POLES,
    DEFAULT_Q,
    DEFAULT_Q_INTEGRAL,
    DESIGNS,
    FEEDFORWARDS,
    INTEGRAL_POLE,
    MAX_POLE,
    MIN_POLE,
    ControllerConfig,
)
from quadcore.downwash import B_DECAY, DEPTH, S_SPREAD, WIDTH
from quadcore.export import ENCODINGS, FORMATS, GROUND, MAX_PIECES, UNSAFE, ExportOptions
from quadcore.fields import describe
from quadcore.formations import Formation
from quadcore.metrics import WARNING_CODES, Limits
from quadcore.params import LUUKKONEN_DRAG, QuadParams
from quadcore.plan import ASSIGNMENTS, MAX_CHANGES, FormationChange, Landing, Takeoff
from quadcore.scenario import field_catalog
from quadcore.sensing import KINDS, OUTPUTS, Estimator, Noise, Sensing
from quadcore.start import Start
from quadcore.sweep import COLUMNS as SWEEP_COLUMNS
from quadcore.sweep import MODES, SCALES, Sweep, sweepable
from quadcore.tracks import track_catalog
from quadcore.tune import LIMITS as TUNE_LIMITS
from quadcore.wind import MIN_CARRY, Environment, Turbulence

from .. import sweeps, warmup
from ..resources import default_example, load_example, scenario_files
from ..runs import Budget
from ..schemas import Catalog, ErrorResponse, Health, outputs_catalog, without_tuples

router = APIRouter(prefix="/api", tags=["catalog"])
ScenarioName = enum.Enum("ScenarioName", {n: n for n in scenario_files()}, type=str)  # type: ignore[misc]
"""The shipped scenarios' names: the path parameter's schema lists them."""


def catalog() -> dict[str, Any]:
    """Read from the core's field declarations: nothing here is typed twice."""
    top, controller = describe(Scenario), describe(ControllerConfig)
    return {
        "fields": field_catalog(),
        "n_drones": top["n_drones"],
        "tracks": track_catalog(),
        "formations": {"shapes": {name: desc for name, (_, desc) in SHAPES.items()}, "parameters": describe(Formation)},
        "models": top["model"]["choices"],
        "start_kinds": START_KINDS,
        "start": describe(Start),
        "controller": {
            "chains": CHAINS,
            "default_poles": {k: [p.real for p in v] for k, v in DEFAULT_POLES.items()},
            "pole_rule": f"real part in [-{MAX_POLE:g}, -{MIN_POLE:g}], |im| ≤ {MAX_POLE:g} rad/s, complex poles with their conjugates; "
            "a pole is a number or [re, im]",
            "parameters": controller,
            "cone_angle": controller["cone_angle"],
            "designs": DESIGNS,
            "feedforwards": FEEDFORWARDS,
            "default_lqr_q": {k: list(v) for k, v in DEFAULT_Q.items()},
            "default_lqr_q_integral": {k: list(v) for k, v in DEFAULT_Q_INTEGRAL.items()},
            "integral_poles": INTEGRAL_POLE,
            "tune_limits": TUNE_LIMITS,
        },
        "duration": top["duration"],
        "sample_rate": top["sample_rate"],
        "params": describe(QuadParams),
        "limits": describe(Limits),
        "cross_rules": list(Scenario.CROSS_RULES),
        "warning_codes": WARNING_CODES,
        "outputs": outputs_catalog(),
        "budget": Budget().to_dict(),
        "sweeps": {"paths": sweepable(), "modes": list(MODES), "scales": list(SCALES), "columns": SWEEP_COLUMNS,
                   "limits": sweeps.limits(), "cross_rules": list(Sweep.CROSS_RULES)},  # fmt: skip
        "plan": {"formation_change": describe(FormationChange), "takeoff": describe(Takeoff), "landing": describe(Landing),
                 "assignments": ASSIGNMENTS, "max_changes": MAX_CHANGES},
        "export": {"formats": FORMATS, "options": describe(ExportOptions), "max_pieces": MAX_PIECES, "encodings": ENCODINGS,
                   "ground": GROUND, "unsafe_codes": list(UNSAFE), "crazyflie_memory": crazyflie.MEMORY},  # fmt: skip
        "air": {"environment": describe(Environment), "turbulence": describe(Turbulence), "drag": describe(QuadParams)["drag"],
                "luukkonen_drag": LUUKKONEN_DRAG, "runs": top["runs"], "min_carrying_wind": MIN_CARRY,
                "model": "Dryden (MIL-F-8785C), one frozen field carried by the mean wind; null σ and L: the low-altitude form",
                "downwash": {"model": "momentum theory at the rotors (v_i = sqrt(T / 2ρA), A = 4πR²), a turbulent round jet below "
                                      "(Pope 2000 §5.1, Hussein et al. 1994): U_c = 2 v_i B d / (Δz + B d), r_½ = S (Δz + B d), "
                                      "Gaussian across; wakes combined by the root of the sum of squares (Katić et al. 1986); "
                                      "through params.drag; the linear model at the references and hover thrust",
                             "B": B_DECAY, "S": S_SPREAD, "depth_cutoff_Bd": DEPTH, "width_cutoff_half_widths": WIDTH},
                "ground_effect": "T / (1 − (R/4z)²) (Cheeseman and Bennett 1955), z taken no lower than R/2 (at most 4/3); "
                                 "the nonlinear model"},
        "sensing": {"sensing": describe(Sensing), "noise": describe(Noise), "estimator": describe(Estimator),
                    "estimators": KINDS, "outputs": OUTPUTS, "cross_rules": list(Sensing.CROSS_RULES)},
        "default_scenario": default_example(),
        "scenarios": sorted(scenario_files()),
    }


@router.get("/catalog", summary="Every field with unit, default, range and meaning; registries; budget", response_model=Catalog)
def get_catalog() -> dict[str, Any]:
    return catalog()


@router.get("/health", summary="Liveness, and whether the simulators are compiled yet", response_model=Health)
async def health() -> dict[str, Any]:  # (in the event loop: answered while every worker thread is busy)
    return {"status": "ok", "compiled": warmup.all_ready()}


@router.get("/scenarios", summary="The thesis scenario files: name → description", response_model=dict[str, str])
def list_scenarios() -> dict[str, str]:
    return {name: str(load_example(name).get("description", "")) for name in scenario_files()}


@router.get(
    "/scenarios/{name}",
    summary="One thesis scenario, ready to POST to /api/simulate",
    responses={
        200: {"content": {"application/json": {"schema": without_tuples(Scenario.schema())}}, "description": "a scenario"},
        404: {"model": ErrorResponse, "description": "no such scenario"},
    },
)
def get_scenario(name: ScenarioName) -> JSONResponse:
    key = str(name.value)
    if key not in scenario_files():  # pragma: no cover - the path's enum refuses it first
        return JSONResponse(status_code=404, content={"detail": [{
            "loc": ["path", "name"], "field": "name", "type": "not_found",
            "msg": f"no scenario {key!r}; available: {sorted(scenario_files())}"}]})  # fmt: skip
    return JSONResponse(load_example(key))
