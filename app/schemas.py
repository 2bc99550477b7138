"""The REST API's typed shapes: request bodies read from the core's field declarations,
response models (pydantic) for every JSON answer, one error shape for every 4xx."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from quadcore import Scenario
from quadcore.metrics import SAFETY_CODES, WARNING_CODES

from .outputs import EXTRAS, FORMATS

Num = float | None  # a number, or null where it is not finite


DOCS_EXAMPLE: dict[str, Any] = {
    "description": "A small show for trying the API: 5 drones take off, change from a V to a line and land (no warning)",
    "n_drones": 5, "duration": 30.0, "start": {"kind": "below"}, "controller": {"feedforward": "flat"}, "sample_rate": 20.0,
    "takeoff": {"duration": 4.0},
    "formation_changes": [{"at": 8.0, "duration": 4.0, "formation": {"shape": "line", "spacing": 1.2}, "assignment": "optimal"}],
    "landing": {"at": 21.0, "duration": 6.0},
}  # fmt: skip
"""The operations' example body: small enough that Swagger's "Try it out" answers at once (5 drones,
20 Hz: about 600 kB of JSON from /api/simulate; the designer's first design is 21 drones × 52 s)."""


def scenario_body(example: dict[str, Any] | None = None) -> dict[str, Any]:
    """OpenAPI ``requestBody`` for a scenario: the JSON Schema read from the declarations, and
    an example (default: :data:`DOCS_EXAMPLE`)."""
    schema = Scenario.schema()
    return {
        "required": True,
        "content": {"application/json": {"schema": schema, "example": example or DOCS_EXAMPLE}},
    }


def planned_example() -> dict[str, Any]:
    """The example with a formation change (the change search's): :data:`DOCS_EXAMPLE` has one."""
    return DOCS_EXAMPLE


def without_tuples(schema: Any) -> Any:
    """The schema with every tuple (``prefixItems``) loosened to "each item is one of these":
    still true of the data, and readable by validators that lack Draft 2020-12 tuples (used for
    responses; schemathesis rewrites tuples in response schemas into a form it then refuses)."""
    if isinstance(schema, list):
        return [without_tuples(x) for x in schema]
    if not isinstance(schema, dict):
        return schema
    out = {k: without_tuples(v) for k, v in schema.items()}
    if "prefixItems" in out:
        out["items"] = {"anyOf": out.pop("prefixItems")}
    return out


class ErrorDetail(BaseModel):
    loc: list[str | int] = Field(description="where: 'body' or 'query', then the field's path")
    field: str = Field(description="the field, as a dotted path (controller.poles.x[3])")
    msg: str = Field(description="what is wrong and what is allowed")
    type: str = Field(description="error kind")


class ErrorResponse(BaseModel):
    """A 4xx answer: each problem names its field."""

    detail: list[ErrorDetail]


ERRORS: dict[int | str, dict[str, Any]] = {
    413: {"model": ErrorResponse, "description": "request body too large"},
    422: {"model": ErrorResponse, "description": "invalid input: each detail names its field and what is allowed"},
}


class FlightWarningOut(BaseModel):
    code: str = Field(description="one of: " + ", ".join(WARNING_CODES) + "; unsafe to fly: " + ", ".join(SAFETY_CODES))
    message: str
    drones: list[int]
    time: Num = Field(None, description="s, the moment that shows it (the closest approach, the worst tilt, …); null: no one moment")


class TransitionOut(BaseModel):
    """The closest approach of two drones during one take-off, formation change or landing."""

    model_config = ConfigDict(extra="forbid")
    kind: Literal["takeoff", "change", "landing"]
    index: int = Field(description="which formation change (0-based); 0 for a take-off or landing")
    name: str
    start: float = Field(description="s")
    end: float = Field(description="s")
    min_separation: Num = Field(description="m, on the flown paths during the blend; null for one drone")
    pair: list[int] | None = Field(description="the closest pair")
    time: Num = Field(description="s, when they were closest")
    safe: bool = Field(description="flown to its end with no two drones within limits.safety_distance (or inside limits.safety_ellipsoid)")
    flown: bool = Field(description="false where the data end (a divergence) before the blend does")


class MetricsOut(BaseModel):
    model_config = ConfigDict(extra="forbid")
    status: Literal["ok", "diverged"]
    settling_time: Num = Field(description="s, when every drone stays within the tolerance; null: never")
    settling_times: list[Num] = Field(description="per drone, s; null: never")
    steady_error: Num = Field(description="m, largest error over the last 10 % of the flight")
    final_error: Num = Field(description="m, largest error at the last sample")
    min_separation: Num = Field(description="m; null for one drone")
    min_separation_pair: list[int] | None
    min_separation_time: Num = Field(description="s")
    too_close: list[int]
    max_tilt_deg: Num
    max_tilt_drone: int
    max_tilt_time: Num = Field(description="s")
    max_rotor_speed: Num = Field(description="rad/s, largest commanded")
    rotor_limit: Num = Field(description="rad/s")
    saturated_fraction: Num
    saturated_drones: list[int]
    transitions: list[TransitionOut] = Field(description="each take-off, formation change and landing, checked")
    min_clearance: Num = Field(None, description="with limits.safety_ellipsoid: the least ‖diag(1/rx, 1/ry, 1/rz)(p_i − p_j)‖ "
                                                 "over the flight (below 1: too close); null with the sphere or one drone")
    clearance_pair: list[int] | None = Field(None, description="the pair of min_clearance")
    clearance_time: Num = Field(None, description="s, when min_clearance was reached")
    planned_min_separation: Num = Field(None, description="m, the closest the planned paths bring two drones over the whole "
                                                          "plan (flown or not); null for one drone")
    planned_separation_pair: list[int] | None = Field(None, description="the pair of planned_min_separation")
    planned_separation_time: Num = Field(None, description="s, when the planned paths are closest")
    plan_breaks: bool = Field(False, description="the planned paths themselves break the safety check (warning "
                                                 "plan_separation): no controller can fix that")
    limits: dict[str, float | list[float]]
    units: dict[str, str]


Series = list[Num]
Grid2 = list[list[Num]]
Grid3 = list[list[list[Num]]]


class SpreadOut(BaseModel):
    """What ``runs`` flights of one design (turbulence seeds seed, seed + 1, …) say together."""

    model_config = ConfigDict(extra="forbid")
    runs: int
    seeds: list[int] = Field(description="run r's seed")
    close_share: float = Field(description="share of runs in which two drones came within limits.safety_distance")
    close_runs: int
    diverged_runs: int
    min_separation: list[Num] = Field(description="per run, m (null for one drone)")
    pairs: list[list[int] | None] = Field(description="per run, the closest pair")
    min_separation_worst: Num = Field(description="m, the smallest over the runs")
    worst_run: int = Field(description="the run with the smallest separation")
    max_tilt_deg: list[Num] = Field(description="per run, the largest tilt of any drone")
    max_tilt_worst_deg: Num
    saturated_fraction: list[Num] = Field(description="per run, the largest share of samples with a rotor command outside [0, ω_max]")
    saturated_worst: Num
    percentiles: list[float] = Field(description="the columns of error_percentiles")


class FlightOut(BaseModel):
    """A flown scenario (``format=json``). Arrays are n_times × n_drones × …; see ``shapes``."""

    model_config = ConfigDict(extra="forbid")
    status: Literal["ok", "diverged"]
    message: str
    model: Literal["linear", "nonlinear"]
    warnings: list[FlightWarningOut]
    diverged_at: Num = Field(description="s, first divergence; null if none")
    n_drones: int
    metrics: MetricsOut
    integrator_step: float = Field(description="s")
    t: Series
    positions: Grid3
    references: Grid3
    attitudes: Grid3
    tracking_error: Grid2
    states: Grid3 | None = None
    rotor_speeds: Grid3 | None = None
    inputs: Grid3 | None = None
    spread: SpreadOut | None = Field(None, description="with runs > 1: the runs' spread (run 0's flight is the one shown)")
    spread_t: Series | None = None
    error_percentiles: Grid2 | None = None
    wake_speeds: Grid2 | None = Field(None, description="with environment.downwash: each drone's wake speed, m/s")
    shapes: dict[str, str]


class AnalysisOut(BaseModel):
    """The linear design of a scenario."""

    model_config = ConfigDict(extra="forbid")
    A: list[list[Num]] = Field(description="12 × 12 hover linearisation")
    B: list[list[Num]] = Field(description="12 × 4")
    C: list[list[float]] = Field(description="4 × 12, outputs x, y, z, ψ")
    controllability_rank: int
    observability_rank: int
    design: Literal["poles", "lqr"] = Field(description="how the gains were designed")
    integral: bool = Field(description="integral action: one more state per chain")
    feedforward: Literal["hover", "flat"]
    pole_scale: float = Field(description="factor on every pole")
    designed_for_flown_drone: bool = Field(description="false when controller.design_params differ from params")
    poles: dict[str, list[float | list[float]]] = Field(
        description="the closed-loop poles of the design (placed, or LQR's), after pole_scale; rad/s ([re, im] when complex)")
    gains: dict[str, list[Num]] = Field(description="per chain, k₁ … kₙ (with integral action the integrator's gain first)")
    K: list[list[Num]] = Field(description="4 × 12 (4 × 16 with integral action) block-diagonal feedback")
    closed_loop_eigenvalues: list[list[Num]] = Field(description="eig(A′ − B′K), [re, im] pairs, rad/s")
    flown_closed_loop_eigenvalues: list[list[Num]] = Field(
        description="the flown drone's hover linearisation under the design's gains, [re, im] pairs, rad/s")
    flown_stable: bool = Field(description="every flown closed-loop pole has a negative real part")
    rotor_time_constant: float | None = Field(
        description="s, the flown drone's rotor lag (params.rotor_time_constant): the flown poles and the margins include it, "
                    "one more pole per chain; null: instantaneous rotors")
    margins: dict[str, dict[str, Num]] = Field(
        description="per chain, of the flown drone's loop: gain_margin (factor at the first phase crossover), phase_margin (deg), "
                    "delay_margin (s), gain_crossover and phase_crossover (rad/s), upper_gain_margin_db (> 0) and "
                    "lower_gain_margin_db (< 0: a chain of integrators is unstable at too low a gain too), the stable interval of "
                    "the loop gain from every crossover; null: infinite or none")
    nominal_margins: dict[str, dict[str, Num]] = Field(description="the same for the drone the controller was designed for")
    cone_angle: float = Field(description="deg")
    in_cone: bool
    chain_in_cone: dict[str, bool] = Field(description="per chain, whether its poles lie in the cone")
    settling_times: dict[str, Num] = Field(description="per chain, 2 % settling, s; null: slower than any flight")
    flown_settling_times: dict[str, Num] = Field(
        description="the same for the flown drone under the design's gains (with the rotors' lag where it has one)")
    outputs: list[str] = Field(description="the rows of C: the measured outputs")
    units: dict[str, str]
    estimator: dict[str, Any] = Field(description="sensing's state estimator: kind, outputs, measured states, period (s), "
                                                  "its error poles per chain ([re, im], rad/s), the observability rank of "
                                                  "the output map used and, for the Kalman filter, each state's predicted σ")


class TrialOut(BaseModel):
    model_config = ConfigDict(extra="forbid")
    pole_scale: float
    safe: bool
    broken: list[str] = Field(description="limits broken: keys of limits")
    details: list[str] = Field(description="what was measured against which limit")
    excess: float | None = Field(description="how far past its limits: the largest share by which the separation fell short, the tilt "
                                             "or the saturated share went past its limit (0: safe; null: diverged)")


class TuneOut(BaseModel):
    """The fastest safe speed of a design's pole pattern."""

    model_config = ConfigDict(extra="forbid")
    pole_scale: float | None = Field(description="the fastest safe controller.pole_scale; null: none found")
    scenario: dict[str, Any] | None = Field(description="the design at that pole_scale")
    binding: list[str] = Field(description="the limits broken 5 % faster (keys of limits)")
    beyond: TrialOut | None = Field(description="the flight 5 % faster than the answer")
    trials: list[TrialOut] = Field(description="every flight of the search, in order")
    converged: bool = Field(description="false when the search ran out of time")
    elapsed: float = Field(description="s")
    message: str
    limits: dict[str, str] = Field(description="limit key → meaning")


class ChangeTrialOut(BaseModel):
    model_config = ConfigDict(extra="forbid")
    duration: float = Field(description="s, the change's duration flown")
    safe: bool
    broken: list[str] = Field(description="limits broken: keys of limits")
    details: list[str] = Field(description="what was measured against which limit")
    excess: float | None = Field(description="how far past its limits: the largest share by which the separation fell short, the tilt "
                                             "or the saturated share went past its limit (0: safe; null: diverged)")


class ChangeSearchOut(BaseModel):
    """The shortest safe duration of one formation change."""

    model_config = ConfigDict(extra="forbid")
    index: int = Field(description="the change searched (0-based)")
    duration: float | None = Field(description="s, the shortest safe duration found; null: none up to the longest")
    scenario: dict[str, Any] | None = Field(description="the design with that duration")
    binding: list[str] = Field(description="the limits broken 10 % shorter (keys of limits)")
    shorter: ChangeTrialOut | None = Field(description="the flight 10 % shorter than the answer")
    trials: list[ChangeTrialOut] = Field(description="every flight of the search, in order")
    window: list[float] = Field(description="s, [start, end] judged: the change's start to the next event's or the flight's end")
    longest: float = Field(description="s, the longest duration the plan leaves the change")
    converged: bool
    elapsed: float = Field(description="s")
    message: str
    limits: dict[str, str] = Field(description="limit key → meaning")


class Health(BaseModel):
    status: Literal["ok"]
    compiled: bool = Field(description="every simulator loop is compiled for this machine (false while serve's "
                                       "background warm-up runs; a request meanwhile may wait for numba)")


class Info(BaseModel):
    designer_url: str | None
    docs: str
    catalog: str
    version: str


class NotFound(BaseModel):
    detail: list[ErrorDetail]


class Catalog(BaseModel):
    """What a client needs to build a form: every field's unit, default, range and meaning."""

    fields: dict[str, dict[str, Any]] = Field(description="every scenario field by dotted path")
    n_drones: dict[str, Any]
    tracks: dict[str, dict[str, Any]]
    formations: dict[str, Any]
    models: list[str]
    start_kinds: dict[str, str]
    start: dict[str, dict[str, Any]]
    controller: dict[str, Any]
    duration: dict[str, Any]
    sample_rate: dict[str, Any]
    params: dict[str, dict[str, Any]]
    limits: dict[str, dict[str, Any]]
    cross_rules: list[str]
    warning_codes: dict[str, str]
    outputs: dict[str, Any]
    budget: dict[str, int]
    sweeps: dict[str, Any] = Field(description="what a sweep may vary (numeric fields by path), its modes, result columns and bounds")
    plan: dict[str, Any] = Field(description="formation_changes entries, takeoff and landing: their fields, the assignments")
    export: dict[str, Any] = Field(description="POST /api/export: its formats and options")
    air: dict[str, Any] = Field(description="environment (wind, Dryden turbulence), params.drag and runs: their fields and ranges")
    sensing: dict[str, Any] = Field(description="sensing: noise levels, rate, outputs and the estimators, their fields and ranges")
    default_scenario: dict[str, Any] = Field(description="the designer's starting design (a thesis figure)")
    scenarios: list[str]


def outputs_catalog() -> dict[str, Any]:
    return {
        "formats": {f.name: {"media_type": f.media_type, "suffix": f.suffix, "description": f.description} for f in FORMATS.values()},
        "extras": EXTRAS,
    }


class SweepJobOut(BaseModel):
    """A sweep job: its progress and, once finished, its table (GET with format=json)."""

    id: str = Field(description="the job's id: GET/DELETE /api/sweeps/{id}")
    status: Literal["running", "done", "cancelled", "timed_out", "failed", "interrupted"] = Field(
        description="done: every design flown; cancelled (DELETE), timed_out and interrupted (the server stopped while it ran) "
                    "keep the rows done; timed_out and interrupted jobs resume (POST /api/sweeps/{id}/resume)")
    done: int = Field(description="designs flown so far")
    total: int = Field(description="designs in the sweep")
    elapsed: float = Field(description="s since the job started (until it finished)")
    paths: list[str] = Field(description="the varied fields, the table's first columns after design")
    error: str | None = Field(description="why a failed job failed")
    engine: str | None = Field(description="where it ran (embedded or the scheduler's address, workers and threads)")
    finished: bool = Field(description="no more rows will come")
    columns: list[str] | None = Field(None, description="the table's columns (once finished)")
    rows: list[dict[str, Any]] | None = Field(None, description="one object per design, in design order (once finished: an "
                                                                "interrupted job's rows so far); NaN as null")
