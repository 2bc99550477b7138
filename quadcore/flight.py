"""A scenario flown: prepared once (:func:`prepare`), flown (``simulate.fly``), measured (``metrics``).

``run(scenario)`` is the whole path; a caller that flies one scenario with several controllers
(``tune``, a sweep) prepares it once and flies ``prepared.with_design(…)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .controller import ControllerDesign
from .metrics import FlightMetrics, FlightWarning, RunSpread, SpreadBuilder, flight_metrics
from .plan import Plan
from .scenario import Scenario, formation_terms, plan
from .sensing import measurement_noise
from .simulate import FlightResult, PreparedFlight, Workspace, beside, each_beside, fly
from .tracks import evaluate, positions
from .wind import Airflow


@dataclass(frozen=True)
class Flight:
    """A scenario that was flown: its controller design, the result and the metrics."""

    scenario: Scenario
    design: ControllerDesign
    result: FlightResult  # the flight with the scenario's seeds (run 0)
    metrics: FlightMetrics  # of that flight, with the spread's warnings
    spread: RunSpread | None = None  # with runs > 1: what all the runs say together


def prepare(scenario: Scenario, design: ControllerDesign | None = None) -> PreparedFlight:
    """The scenario as the engine flies it: its terms (every phase of its plan), start states,
    controller (``design``: the scenario's own when None), estimator and air."""
    pl = plan(scenario)
    if pl is not None:
        terms, lag, schedule, windows = pl.terms, pl.lag, pl.schedule, pl.windows
        ref0 = pl.evaluate(np.zeros(1))[0, :, :3, 0]
    else:
        terms, lag = formation_terms(scenario, scenario.formation)
        schedule, windows = np.zeros((0, 2)), ()
        ref0 = evaluate(terms, np.zeros(1), lag)[0, :, :3, 0]
    s0 = scenario.start.states(scenario.n_drones, ref0)
    return PreparedFlight(
        model=scenario.model, params=scenario.params, design=design or scenario.controller.designed(), terms=terms, lag=lag,
        start_states=s0, duration=scenario.duration, sample_rate=scenario.sample_rate,
        design_params=scenario.controller.design_params, feedforward=scenario.controller.feedforward, schedule=schedule,
        estimator=scenario.estimator(), airflow=airflow(scenario, terms, lag, pl), windows=windows,
        air_density=scenario.environment.air_density, downwash=scenario.environment.downwash,
        ground_effect=scenario.environment.ground_effect,
    )  # fmt: skip


def airflow(scenario: Scenario, terms, lag, pl: Plan | None) -> Airflow | None:
    """The wind the drones meet at their reference positions on the sample grid (``wind.Airflow``:
    run r's with the turbulence seed + r); None where the air exerts no force (still air, or no drag)."""
    env = scenario.environment
    if env.calm or not any(scenario.params.drag):
        return None
    t = np.arange(scenario.n_samples) / scenario.sample_rate
    at = pl.evaluate(t)[:, :, :3, 0] if pl is not None else positions(terms, t, lag)
    return Airflow(env, at, scenario.sample_rate)


def step_factor(scenario: Scenario) -> float:
    """How many more right-hand sides a nonlinear sample of this scenario costs for its rotor lag
    (≥ 1): the integrator's step is at most 0.1 over the fastest rate it follows, 1/τ with a fast
    rotor lag (``simulate.integrator_step``); work budgets count drone-samples × this."""
    tau = scenario.params.rotor_time_constant
    if scenario.model.value != "nonlinear" or tau is None:
        return 1.0
    from .simulate import MAX_STEP, STEP_TIMES_POLE, fastest_rate

    shortest = min([c.duration for c in scenario.formation_changes] + [b.duration for b in (scenario.takeoff, scenario.landing) if b],
                   default=None)  # fmt: skip
    terms = scenario.track.terms(np.zeros(1), "radius")
    design = scenario.controller.designed()
    step = min(MAX_STEP, STEP_TIMES_POLE / fastest_rate(design, terms, shortest))
    return max(1.0, step / min(MAX_STEP, STEP_TIMES_POLE / fastest_rate(design, terms, shortest, tau)))


MAX_STACK = 500_000  # drone-samples flown at once by the runs (their outputs: 72 bytes each, 36 MB)


def fly_runs(scenario: Scenario, flight: PreparedFlight, runs: int, record_states: bool, record_rotors: bool,
             workspace: Workspace | None, spread: SpreadBuilder | None = None) -> FlightResult:  # fmt: skip
    """Every run of a scenario, as many at once as MAX_STACK allows; returns run 0's flight, and
    adds every run to ``spread`` (memory: run 0's arrays, a chunk of runs' and the spread's errors)."""
    n = scenario.n_drones
    per = max(1, MAX_STACK // (n * scenario.n_samples))
    per = -(-runs // -(-runs // per))  # as many in each chunk as the chunks allow (20 runs in 7s: 7, 7, 6)
    est = flight.estimator
    n_meas = 0 if est is None else max(1, (scenario.n_samples - 1) // est.every)

    def noise_of(chunk: range) -> np.ndarray | None:
        return None if est is None else np.concatenate([measurement_noise(est, n_meas, n, scenario.sensing.seed + r) for r in chunk], axis=1)

    # the chunks of runs, each with its runs' wind and noise made for it (memory: one chunk's wind,
    # two chunks' noise); a chunk's noise is drawn on the flights' pool while its wind is made here
    # (both release Python's lock)
    chunks = [range(r0, min(r0 + per, runs)) for r0 in range(0, runs, per)]
    noise_made = beside(noise_of, chunks[0])
    air = flight.airflow
    # chunks of two or more runs return copies of their runs: the next chunk flies in the same
    # memory (fresh memory is faulted in page by page)
    chunk_space = Workspace() if runs > 1 and per > 1 else workspace if runs == 1 else None
    first: FlightResult | None = None
    for i_chunk, chunk in enumerate(chunks):
        m = len(chunk)
        wind = None
        if air is not None:  # each run's field on the pool (numpy's work in it releases Python's lock)
            shape = (scenario.n_samples, m * n, 3)
            wind = np.empty(shape) if chunk_space is None else chunk_space.empty("wind", shape)
            each_beside([(air.sample, seed_offset, wind[:, i * n : (i + 1) * n]) for i, seed_offset in enumerate(chunk)])
        noise = noise_made.result()
        if i_chunk + 1 < len(chunks):
            noise_made = beside(noise_of, chunks[i_chunk + 1])
        flown = fly(flight, runs=m, wind=wind, noise=noise, record_states=record_states, record_rotors=record_rotors, workspace=chunk_space)
        first = first or flown[0]
        if spread is not None:  # each run's measures on the pool, gathered in order
            for measured in each_beside([(SpreadBuilder.measure, spread, r) for r in flown]):
                spread.add(measured)
        del flown
    assert first is not None
    return first


def run(scenario: Scenario, *, record_states: bool = False, record_rotors: bool = False, workspace: Workspace | None = None,
        prepared: PreparedFlight | None = None) -> Flight:  # fmt: skip
    """Fly a scenario: design the controller, simulate, and measure (``workspace``: reuse its
    memory for the outputs, see :class:`~quadcore.simulate.Workspace`; ``prepared``: the scenario
    already prepared). With ``runs`` > 1 every run is flown (vectorised over runs × drones); the
    result and metrics are run 0's (the scenario's seeds), ``Flight.spread`` the runs' spread."""
    flight = prepared or prepare(scenario)
    builder = None
    if scenario.runs > 1:
        seeds = tuple(scenario.seed + r for r in range(scenario.runs))
        builder = SpreadBuilder(scenario.n_samples, scenario.n_drones, scenario.runs, seeds, scenario.limits, scenario.sample_rate)
    result = fly_runs(scenario, flight, scenario.runs, record_states, record_rotors, workspace, builder)
    n_flown = result.references.shape[0]
    planned = None if n_flown == scenario.n_samples else np.concatenate([result.references, flight.planned_positions(n_flown)])
    metrics = explain(scenario, flight_metrics(result, scenario.limits, windows=flight.windows, planned=planned), flight.windows,
                      flight.design)  # fmt: skip
    spread = None
    if builder is not None:
        spread = builder.finish()
        metrics = replace(metrics, warnings=metrics.warnings + spread.warnings(scenario.limits))
    return Flight(scenario=scenario, design=flight.design, result=result, metrics=metrics, spread=spread)


VIVIANI_WHY = (" Why: on Viviani's curve the thesis's offsets (offset_mode 'radius') scale x and y by χ + δ, so every "
               "lateral offset passes through x = y = 0 where cos ωτ = 0; formation.offset_mode 'normal' keeps the distance.")  # fmt: skip


def plan_remedies(scenario: Scenario, pair: tuple[int, int], time: float, windows: tuple = ()) -> tuple[str, str]:
    """Where the planned paths of ``pair`` meet at ``time`` (s) — "during formation change 1" or
    "in the first formation" — and what would part them, in words (the design's own fields)."""
    f = scenario.formation
    inside = [w for w in windows if w.start <= time <= w.end]
    if inside:
        w = inside[0]
        where = f"during {w.name} ({w.start:g}-{w.end:g} s)"
        if w.kind == "change":
            change = scenario.formation_changes[w.index]
            fixes = [f"a larger spacing of the formation changed to (formation_changes[{w.index}].formation.spacing, "
                     f"now {change.formation.spacing:g} m)"]
            if change.assignment == "keep":
                fixes.insert(0, f"formation_changes[{w.index}].assignment 'optimal' (the drones keep their slot numbers now, so paths cross)")
            return where, "; ".join(fixes)
        ground = ("the ground grid (start.kind 'ground' with start.spacing ≥ the safety distance)" if scenario.start.kind != "ground"
                  else f"a wider ground grid (start.spacing, now {scenario.start.spacing:g} m)")  # fmt: skip
        return where, f"take off from and land on {ground}, or a larger formation.spacing (now {f.spacing:g} m)"
    phase = sum(1 for c in scenario.formation_changes if c.at + c.duration <= time)
    form = f if phase == 0 else scenario.formation_changes[phase - 1].formation
    name = "formation.offset_mode" if phase == 0 else f"formation_changes[{phase - 1}].formation.offset_mode"
    where = "in the first formation" if phase == 0 else f"in the formation of change {phase}"
    if scenario.track.kind == "viviani" and form.offset_mode == "radius":  # no spacing parts them: every offset meets there
        return where, f"{name} 'normal' (on Viviani's curve the thesis's radius offsets all meet where cos ωτ = 0, whatever their spacing)"
    fixes = []
    prefix = "formation" if phase == 0 else f"formation_changes[{phase - 1}].formation"
    fixes.append(f"a larger {prefix}.spacing (now {form.spacing:g} m)")
    if form.shape in ("v", "heights", "column"):
        fixes.append(f"a longer {prefix}.lag (now {form.lag:g} s)")
    if form.shape == "heights":
        fixes.append(f"a larger {prefix}.height_step (now {form.height_step:g} m)")
    return where, "; ".join(fixes)


def explain(scenario: Scenario, metrics: FlightMetrics, windows: tuple = (), design: ControllerDesign | None = None) -> FlightMetrics:
    """Warnings that the design itself explains get the reason: planned paths that meet (no
    controller can part them: what would); the thesis's Viviani V brings drones with different
    lateral offsets together where cos ωτ = 0; a wind or downwash without drag does nothing; the
    linear model has no ground effect; a design (``design``) whose poles leave the cone is noted."""
    cone = scenario.controller.cone_angle
    if design is not None and not design.in_cone(cone):
        outside = [c for c in ("x", "y", "z", "yaw") if not design.in_cone(cone, c)]
        how = "the LQR design's poles lie" if scenario.controller.design == "lqr" else "the chosen poles lie"
        metrics = replace(metrics, warnings=(*metrics.warnings, FlightWarning(
            "cone", f"{how} outside the {cone:g}° cone in the {', '.join(outside)} chain{'s' if len(outside) > 1 else ''}: "
                    "less damped than the design asks; move the poles (or the LQR weights) or widen controller.cone_angle")))  # fmt: skip
    if metrics.plan_breaks and metrics.planned_separation_pair is not None and metrics.planned_separation_time is not None:
        (a, b), when = metrics.planned_separation_pair, metrics.planned_separation_time
        where, fixes = plan_remedies(scenario, (a, b), when, windows)
        metrics = replace(metrics, warnings=(*metrics.warnings, FlightWarning(
            "plan_separation",
            f"the planned paths themselves bring #{a} and #{b} within {scenario.limits.words()} "
            f"({metrics.planned_min_separation:.3f} m apart at t = {when:.2f} s, {where}): no controller can fix that; "
            f"what would: {fixes}", (a, b), when)))  # fmt: skip
    if scenario.environment.speed > 0 and not any(scenario.params.drag):
        still = FlightWarning("still_air", "environment.wind is set but params.drag is [0, 0, 0]: the air exerts no force on this model; "
                                           "set params.drag (the thesis's source model, Luukkonen 2011, has 0.25 kg/s per axis)")  # fmt: skip
        metrics = replace(metrics, warnings=(*metrics.warnings, still))
    env = scenario.environment
    if env.downwash and scenario.params.drag[2] == 0.0:
        still = FlightWarning("still_air", "environment.downwash is on but params.drag[2] is 0: the wakes exert no force on this model; "
                                           "set params.drag (the thesis's source model, Luukkonen 2011, has 0.25 kg/s per axis)")  # fmt: skip
        metrics = replace(metrics, warnings=(*metrics.warnings, still))
    if env.ground_effect and scenario.model.value == "linear":
        metrics = replace(metrics, warnings=(*metrics.warnings, FlightWarning(
            "not_modelled", "environment.ground_effect acts on the nonlinear model only (the linear model is linearised at hover "
                            "in free air); choose model 'nonlinear' to fly it")))  # fmt: skip
    pair = metrics.min_separation_pair
    if scenario.track.kind != "viviani" or scenario.formation.offset_mode != "radius" or pair is None:
        return metrics
    lateral = scenario.formation.drone_offsets(scenario.n_drones).lateral
    if lateral[pair[0]] == lateral[pair[1]]:
        return metrics
    warnings = tuple(replace(w, message=w.message + VIVIANI_WHY) if w.code == "separation" else w for w in metrics.warnings)
    return replace(metrics, warnings=warnings)
