"""Flying a prepared flight: the thesis's linear model and the full nonlinear model.

A :class:`PreparedFlight` holds everything about a flight that does not change from one flight
of it to the next (its terms, plan, start states, controller, air and sensing); :func:`fly`
hands it to the engine (``quadcore.engine``): one compiled loop per model, over blocks of
drones, on a pool of threads for large flights. Python runs once per flight, never per time
step. The result is a :class:`FlightResult`; a flight that diverges is a result with
``status == "diverged"`` whose arrays stop at the last good sample (never NaN).
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import os
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import layout
from .controller import FEEDFORWARDS, ControllerDesign
from .engine import linear, nonlinear, separation, wake
from .engine.leaves import BARRIER_WAIT, Barrier
from .engine.physics import Constants
from .engine.reference import active, lane_terms
from .errors import InputError
from .params import QuadParams
from .plan import planned_positions, planned_references
from .sensing import EstimatorDesign, augmented_step
from .tracks import TrackTerms
from .variant import FLAT, WIND, Variant

MAX_STEP = 0.04  # s, largest fixed RK4 step of the nonlinear simulator
STEP_TIMES_POLE = 0.1  # h · max|p| ≤ this keeps RK4 far inside its accuracy region
# h · max|p| ≤ this: a 3-stage third-order step (Kutta's) errs per second no more than RK4 at the bound,
# (h p)³/24 · p ≤ (0.1)⁴/120 · p (the methods' leading error terms on ẏ = p y); taken where an
# estimator's measurements force steps that much shorter than accuracy asks (a measurement each
# 10 ms against the 40 ms step: 3 right-hand sides a sample instead of 4)
RK3_STEP_TIMES_POLE = (24.0 * STEP_TIMES_POLE**4 / 120.0) ** (1.0 / 3.0)  # 0.0271
IN_LOOP = layout.LANES  # the most drones a run may have for the loop itself to couple them (downwash: a block holds whole runs)
NO_PLAN = np.zeros((0, 2))
CALM = np.zeros((1, 1, 3))  # no wind samples: still air
NO_NOISE = np.zeros((1, 1, 1))
NO_ORDER = np.zeros(1, dtype=np.int64)  # ``nonlinear.fly``'s order of the drones by cell where it is not stepwise
LINEAR_WAKES = " (downwash: the linear model takes each wake at the drones' reference positions and the hover thrust m g)"


class Model(str, enum.Enum):
    """Which dynamics fly the controller: the thesis's linear hover model or Newton–Euler."""

    LINEAR = "linear"
    NONLINEAR = "nonlinear"


@dataclass(frozen=True)
class FlightResult:
    """A simulated flight of n drones, sampled at n_t times.

    Arrays: ``t`` (n_t,) s; ``positions``, ``references`` (n_t, n, 3) m; ``attitudes``
    (n_t, n, 3) rad as (φ, θ, ψ); ``states`` (n_t, n, 12) and ``rotor_speeds`` (n_t, n, 4)
    rad/s only when asked for. Per drone (n,): ``max_tilt`` rad, ``max_tilt_time`` s,
    ``max_rotor_speed`` rad/s (the largest *commanded* speed; the nonlinear model clips at
    ``rotor_limit``, the linear one ignores the limit), ``saturated_fraction`` (share of samples
    with a command outside [0, ω_max]). After a divergence the arrays stop at the first one;
    the tilt and its time cover the data kept, the rotor figures each drone's own flight.
    """

    model: Model
    status: str  # "ok" | "diverged"
    message: str
    t: np.ndarray
    positions: np.ndarray
    attitudes: np.ndarray
    references: np.ndarray
    states: np.ndarray | None
    rotor_speeds: np.ndarray | None
    max_tilt: np.ndarray
    max_tilt_time: np.ndarray
    max_rotor_speed: np.ndarray
    saturated_fraction: np.ndarray
    rotor_limit: float  # rad/s
    step: float  # s, integrator step (the sample step for the exact linear solution)
    sample_rate: float  # Hz: sample k is at t = k / sample_rate
    diverged_at: float | None = None  # s, first divergence
    diverged_drones: tuple[int, ...] = ()
    estimates: np.ndarray | None = None  # (n_t, n, 12): the estimator's x̂, recorded with the states
    wake_speeds: np.ndarray | None = None  # (n_t, n) m/s: the speed of the wakes each drone stood in (downwash), else None
    order: int = 4  # of the nonlinear integrator: 4 (RK4), 3 where an estimator's measurements force short steps
    # (``RK3_STEP_TIMES_POLE``); 0: the linear model's exact solution
    _error: list = field(default_factory=list, init=False, repr=False, compare=False)  # memo

    @property
    def n_drones(self) -> int:
        return int(self.positions.shape[1])

    @property
    def success(self) -> bool:
        return self.status == "ok"

    def window(self, start: float, end: float) -> tuple[int, int]:
        """The samples k0 … k1 − 1 at times in [start, end] s, within the data kept."""
        n_t = self.positions.shape[0]
        k0 = min(n_t, int(math.ceil(start * self.sample_rate - 1e-9)))
        return k0, min(n_t, int(math.floor(end * self.sample_rate + 1e-9)) + 1)

    @property
    def rotor_ceiling(self) -> float:
        """The highest rotor speed recorded (rad/s), as the loops clip: sqrt(min(ω², ω_max²))."""
        return float(np.sqrt(self.rotor_limit * self.rotor_limit))

    def saturated(self, drones: np.ndarray | None = None) -> np.ndarray | None:
        """(n_t, n): a rotor at 0 or ω_max (the speeds are recorded clipped, so a command outside
        [0, ω_max] shows so); None without recorded rotor speeds. ``drones``: those columns only."""
        if self.rotor_speeds is None:
            return None
        top = self.rotor_ceiling
        speeds = self.rotor_speeds if drones is None else self.rotor_speeds[:, drones]
        return np.asarray(((speeds >= top) | (speeds <= 0.0)).any(axis=2))

    def tracking_error(self) -> np.ndarray:
        """Per-drone position error norm ‖r − p‖ over time, (n_t, n), m (computed once:
        metrics, the API payload and the GUI plot all read it)."""
        if not self._error:
            err = np.empty(self.positions.shape[:2])
            separation.compile_measures()  # (on a first start perhaps the helper's: waited for)
            separation.error_norms(self.references, self.positions, err)
            err.flags.writeable = False
            self._error.append(err)
        return self._error[0]


def tilt_angles(attitudes: np.ndarray) -> np.ndarray:
    """Tilt from level (rad) of attitudes (…, 3) as (φ, θ, ψ): acos(cos φ cos θ)."""
    return np.arccos(np.clip(np.cos(attitudes[..., 0]) * np.cos(attitudes[..., 1]), -1.0, 1.0))


def fastest_rate(design: ControllerDesign, terms: TrackTerms, shortest_blend: float | None = None,
                 rotor_time_constant: float | None = None) -> float:
    """The fastest rate (1/s) the nonlinear integrator must follow: max(|p|, 2 max ω_k, 2π / shortest
    blend, 1/τ of a rotor lag)."""
    rates = [design.fastest_rate]
    if rotor_time_constant is not None:
        rates.append(1.0 / rotor_time_constant)
    if terms.freqs.size:
        rates.append(2.0 * float(np.max(np.abs(terms.freqs))))
    if shortest_blend is not None:
        rates.append(2.0 * math.pi / shortest_blend)
    return max(rates)


def integrator_step(design: ControllerDesign, terms: TrackTerms, sample_step: float, shortest_blend: float | None = None,
                    rotor_time_constant: float | None = None) -> tuple[float, int, int]:
    """The nonlinear RK4 step h (s), samples per macro step, and RK4 steps per macro step.

    h ≤ 0.04 s and h·max(|p|, 2 max ω_k) ≤ 0.1, with p the poles and ω_k the track's
    frequencies (twice the largest, for the harmonics the references carry), and for a planned
    flight 2π over its shortest blend (s), whose smooth step varies on that scale. Where that allows
    a step longer than the sample step, h is a whole number of samples and the samples between
    are Hermite-interpolated; otherwise one sample step is split into n_sub RK4 steps. A test
    shows the result agrees with a tight-tolerance ``solve_ivp`` reference.
    """
    h_max = min(MAX_STEP, STEP_TIMES_POLE / fastest_rate(design, terms, shortest_blend, rotor_time_constant))
    if h_max >= sample_step:
        per_step = int(math.floor(h_max / sample_step + 1e-9))
        return per_step * sample_step, per_step, 1
    n_sub = math.ceil(sample_step / h_max - 1e-9)
    return sample_step / n_sub, 1, n_sub


class Workspace:
    """Output memory kept from one flight to the next (a sweep's worker thread flies hundreds):
    a flight given a workspace writes into the arrays of the previous one instead of fresh
    memory, which the kernel would otherwise fault in page by page (a fifth to a third of a
    21-drone flight's time, measured: 1.08-1.11 s against 1.33-1.67 s for 100 fig14 flights).
    The :class:`FlightResult` of such a flight views that memory: it is valid until the next
    flight with the same workspace. Not shared between threads."""

    def __init__(self) -> None:
        self._flat: dict[str, np.ndarray] = {}

    def empty(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """An uninitialised C-contiguous float array of ``shape`` (the same memory each time)."""
        size = math.prod(shape)
        flat = self._flat.get(name)
        if flat is None or flat.size < size:
            flat = self._flat[name] = np.empty(size)
        return flat[:size].reshape(shape)


# below these, waking threads costs more than it saves: the linear loop's drone-samples (its blocks
# vectorise over drones: 21 drones x 3,001 samples took 8.5 ms in 4 chunks against 6.1 ms in one),
# the nonlinear loop's RK4 stages x drone-samples (21 x 3,001 at 4 samples a step: 15.0 ms against 20.7;
# 11 drones 10.0 against 11.3; with a Kalman filter at every sample 42.7 against 63.0; same minutes)
PARALLEL_MIN_WORK = {"linear": 400_000, "nonlinear": 30_000}
THREADS = os.cpu_count() or 1
PARALLEL = os.environ.get("QUADCORE_PARALLEL", "1") != "0" and THREADS > 1
_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()


_here = threading.local()  # .alone: this thread's flights stay in it (``flights_in_this_thread``)


@contextmanager
def flights_in_this_thread() -> Iterator[None]:
    """The flights inside fly in the calling thread alone, not on the pool: a sweep's worker (the
    sweep spreads its flights over the cores already, and its threads may run at a lower priority)."""
    before = _alone()
    _here.alone = True
    try:
        yield
    finally:
        _here.alone = before


def _alone() -> bool:
    """Inside :func:`flights_in_this_thread`."""
    return getattr(_here, "alone", False)


def _parallel_pays(work: int, model: Model, runs: int) -> bool:
    """Fly in chunks on the pool: runs (many drones, a chunk of runs at most), or enough work."""
    if _alone():
        return False
    return runs > 1 or (PARALLEL and work >= PARALLEL_MIN_WORK[model.value])


def _the_pool() -> ThreadPoolExecutor:
    global _pool
    with _pool_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=THREADS, thread_name_prefix="quadcore-flight")
    return _pool


def beside(fn: Callable[..., Any], *args: Any) -> Future:
    """``fn(*args)`` on the flights' pool while the caller goes on (work that releases Python's lock,
    such as a flight's measurement noise while its wind is made); in the calling thread, done,
    inside :func:`flights_in_this_thread`."""
    if _alone() or not PARALLEL:
        done: Future = Future()
        done.set_result(fn(*args))
        return done
    return _the_pool().submit(fn, *args)


def each_beside(calls: list[tuple[Any, ...]]) -> list[Any]:
    """``[fn(*args) for fn, *args in calls]``, the calls spread over the flights' pool when there are
    several (in order; in the calling thread inside :func:`flights_in_this_thread`)."""
    if len(calls) < 2:
        return [fn(*args) for fn, *args in calls]
    return [f.result() for f in [beside(fn, *args) for fn, *args in calls]]


def _chunks(n: int, unit: int = 1) -> list[tuple[int, int]]:
    """The drone ranges the threads fly: n split evenly in whole units of ``unit`` drones, one range
    a thread (the loops split each into blocks of at most ``layout.LANES`` drones, as even as may be)."""
    units = n // unit
    parts = min(units, THREADS)
    return [(c * units // parts * unit, (c + 1) * units // parts * unit) for c in range(parts)]


def _in_chunks(fly: Callable[[int, int], None], n: int, unit: int = 1) -> None:
    """``fly(j0, j1)`` over chunks of the n drones (whole units of ``unit``) on the pool of threads,
    one per core: the compiled loops release Python's lock, so the chunks run in parallel."""
    pool = _the_pool()
    jobs = [pool.submit(fly, j0, j1) for j0, j1 in _chunks(n, unit)]
    wait(jobs)  # (each writes the flight's outputs: all end before the caller goes on)
    for job in jobs:
        job.result()


def _fly_stepwise(fly: Callable[..., None], n: int, n1: int, runs: int, parallel: bool) -> None:
    """A flight stepped together (``nonlinear.fly``'s ``stepwise``): each thread flies its chunk of
    drones in one call, with its own order of every drone by cell (``wake.receive``), the threads
    meeting at a barrier after each step; in one call where parallel flight does not pay or the C
    library has no barriers."""
    chunks = _chunks(n) if parallel and BARRIER_WAIT is not None else [(0, n)]

    def order() -> np.ndarray:
        return np.tile(np.arange(n1, dtype=np.int64), runs)

    if len(chunks) == 1:
        fly(0, n, order())
        return
    orders = [order() for _ in chunks]
    with Barrier(len(chunks)) as barrier:
        # (every thread must reach the barrier after each step: nothing but the loop itself runs on
        # the pool, each thread's arrays and the leaves made before)
        pool = _the_pool()
        jobs = [pool.submit(fly, j0, j1, o, barrier.address) for (j0, j1), o in zip(chunks[:-1], orders[:-1], strict=True)]
        try:
            fly(*chunks[-1], orders[-1], barrier.address)
        finally:
            for job in jobs:
                job.result()


def _check_run(duration: float, sample_rate: float) -> int:
    for name, v in (("duration", duration), ("sample_rate", sample_rate)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise InputError(name, f"must be a finite number > 0, got {v!r}")
    n_samples = int(round(duration * sample_rate)) + 1
    if n_samples < 2:
        raise InputError("sample_rate", "duration × sample_rate must give at least 2 samples")
    return n_samples


class Integrator:
    """How the nonlinear loop steps (:func:`integrator_step`): step h (s), samples per macro step,
    steps per macro step, and its order (4: RK4, 3: Kutta's third-order steps where an estimator's
    measurements force steps much shorter than accuracy asks)."""

    def __init__(self, step: float, per_step: int, n_sub: int, order: int) -> None:
        self.step, self.per_step, self.n_sub, self.order = step, per_step, n_sub, order


@dataclass(frozen=True, eq=False)
class PreparedFlight:
    """A flight ready for the engine: n drones with the same controller, each on its own reference.

    Parameters
    ----------
    model : ``"linear"`` (exact solution of the thesis's hover model) or ``"nonlinear"``
        (Newton–Euler with rotor saturation, fixed-step RK4).
    params : the drone flown; ``design_params`` the one the controller was designed for (its
        feedforward, error states and mixer), None: ``params``.
    design : the controller's gains; ``feedforward`` ``"hover"`` (the thesis's) or ``"flat"``
        (exact for the nonlinear model; the linear model's hover feedforward is already exact for it).
    terms, lag : the drones' reference terms and time lags (rows,), s (``tracks``); for a planned
        flight (``plan.Plan``) P phases, phase p of drone j in row p·n + j, and ``schedule``
        (P − 1, 2) each blend's start and duration (s).
    start_states : (n, 12) states at t = 0.
    duration : s; sample_rate : Hz. Samples at k / sample_rate, k = 0 … duration·rate.
    estimator : a state estimator (``sensing.design_estimator``, for the design parameters): the
        controller feeds back its estimate; None: the true state.
    airflow : the wind each drone meets (``wind.Airflow``: each run's by its seed), acting through
        ``params.drag``; None: still air.
    air_density : kg/m³.
    downwash : each drone's wake acts on the drones below it (``quadcore.downwash``): the nonlinear
        model flies its drones together, taking the wakes at their positions and thrusts each
        step; the linear one takes them at the reference positions and the hover thrust.
    ground_effect : the ground raises the rotors' thrust near it (``engine.physics.ground_effect``;
        the nonlinear model).
    windows : the blends of a plan (``plan.Window``), for the metrics.
    """

    model: Model | str
    params: QuadParams
    design: ControllerDesign
    terms: TrackTerms
    lag: np.ndarray
    start_states: np.ndarray
    duration: float
    sample_rate: float
    design_params: QuadParams | None = None
    feedforward: str = "hover"
    schedule: np.ndarray = field(default_factory=lambda: NO_PLAN)
    estimator: EstimatorDesign | None = None
    airflow: Any = None
    air_density: float = 1.225
    windows: tuple = ()
    downwash: bool = False
    ground_effect: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "model", Model(self.model))
        _check_run(self.duration, self.sample_rate)
        if self.feedforward not in FEEDFORWARDS:
            raise InputError("controller.feedforward", f"unknown value {self.feedforward!r}; allowed: {list(FEEDFORWARDS)}")
        if self.model is Model.LINEAR and self.controller_params != self.params:
            raise InputError("controller.design_params", "differs from params: the linear model flies the drone the "
                                                         "controller was designed for; choose the nonlinear model to fly another")  # fmt: skip
        rows = self.terms.poly.shape[0]
        sched = np.ascontiguousarray(self.schedule, dtype=float).reshape(-1, 2)
        object.__setattr__(self, "schedule", sched)
        object.__setattr__(self, "lag", np.ascontiguousarray(self.lag, dtype=float).reshape(rows))
        object.__setattr__(self, "start_states", np.ascontiguousarray(self.start_states, dtype=float).reshape(self.n, 12))

    # --- what follows from it (each computed once) -------------------------------------
    @property
    def n(self) -> int:
        """Drones."""
        return self.terms.poly.shape[0] // (self.schedule.shape[0] + 1)

    @property
    def n_samples(self) -> int:
        return int(round(self.duration * self.sample_rate)) + 1

    @property
    def controller_params(self) -> QuadParams:
        return self.params if self.design_params is None else self.design_params

    @functools.cached_property
    def integrator(self) -> Integrator:
        """The nonlinear loop's steps (the linear loop's is the sample step, order 0)."""
        dt = 1.0 / self.sample_rate
        if self.model is Model.LINEAR:
            return Integrator(dt, 1, 1, 0)
        shortest = float(np.min(self.schedule[:, 1])) if self.schedule.shape[0] else None
        tau = self.params.rotor_time_constant
        step, per_step, n_sub = integrator_step(self.design, self.terms, dt, shortest, tau)
        order = 4
        if self.estimator is not None:  # the estimate jumps at measurements: macro steps end on them
            if per_step > 1:
                per_step = max(d for d in range(1, per_step + 1) if self.estimator.every % d == 0)
                step = per_step * dt
            if per_step == 1 and step * fastest_rate(self.design, self.terms, shortest, tau) <= RK3_STEP_TIMES_POLE:
                order = 3
        return Integrator(step, per_step, n_sub, order)

    @functools.cached_property
    def variant(self) -> Variant:
        """What changes this flight's code path (``variant.Variant``)."""
        return Variant.of(self, rk3=self.integrator.order == 3)

    @functools.cached_property
    def lane_terms(self) -> np.ndarray:
        """The terms as the engine's blocks hold them (``engine.reference.lane_terms``)."""
        t = self.terms
        return lane_terms(t.poly, t.cos_amp, t.sin_amp, t.freqs, self.lag, self.schedule.shape[0] + 1)

    @functools.cached_property
    def constants(self) -> Constants:
        """The engine's constants: both drones' parameters (``layout.pack_params``), gains, estimator gain."""
        est = self.estimator
        K = np.zeros((12, 1)) if est is None else np.ascontiguousarray(est.gain)
        idx = np.zeros(1, dtype=np.int64) if est is None else np.array(est.outputs, dtype=np.int64)
        return Constants(layout.pack_params(self.params, air_density=self.air_density),
                         layout.pack_params(self.controller_params, air_density=self.air_density),
                         np.ascontiguousarray(self.design.gain_vector), K, idx)  # fmt: skip

    @functools.cached_property
    def start_reference(self) -> np.ndarray:
        """(n, 4, 5): every drone's reference at t = 0."""
        return planned_references(self.terms, self.lag, self.schedule, np.zeros(1))[0]

    @functools.cached_property
    def linear_steps(self) -> linear.Steps:
        """The linear loop's exact step (``engine.linear.Steps``)."""
        dt = 1.0 / self.sample_rate
        design, params, est = self.design, self.params, self.estimator
        jump, mgain = (np.zeros((12, 12)), np.zeros((12, 1))) if est is None else est.error_jump()
        if est is not None:  # the estimation errors η = e − ê join the errors
            phi, gam, blocks = augmented_step(design, est, params, dt)
        elif any(params.drag):
            phi, gam = design.air_step(dt, params.drag_rates)
            blocks = design.chain_blocks()
        else:
            phi, gam, blocks = design.transition_matrix(dt), np.zeros((1, 3)), design.chain_blocks()
        blocks = np.ascontiguousarray(np.pad(blocks, ((0, 0), (0, 10 - blocks.shape[1])), constant_values=-1))
        return linear.Steps(np.ascontiguousarray(phi), np.ascontiguousarray(gam), blocks, np.ascontiguousarray(jump),
                            np.ascontiguousarray(mgain))  # fmt: skip

    def planned_positions(self, first: int = 0) -> np.ndarray:
        """(n_samples − first, n, 3) m: every drone's planned reference position at samples
        ``first`` … n_samples − 1 (the plan, whatever was flown; ``plan.planned_positions``, positions only)."""
        t = np.arange(first, self.n_samples) / self.sample_rate
        return planned_positions(self.terms, self.lag, self.schedule, t)

    @functools.cached_property
    def linear_wakes(self) -> np.ndarray:
        """(n_samples, n, 3) m/s: the wakes each drone stands in at the reference positions, every
        drone at the hover thrust m g (the linear model's downwash)."""
        t = np.arange(self.n_samples) / self.sample_rate
        pos = np.empty((t.size, self.n, 3))
        for k0 in range(0, t.size, 256):  # the references a few samples at a time (each holds 4 derivatives of 4 channels)
            pos[k0 : k0 + 256] = planned_references(self.terms, self.lag, self.schedule, t[k0 : k0 + 256])[:, :, :3, 0]
        out = np.empty_like(pos)
        p = self.params
        wake.wake_field(pos, p.m * p.g, p.rotor_radius, self.air_density, self.n, out, wake.RECEIVE)
        return out

    def with_design(self, design: ControllerDesign) -> PreparedFlight:
        """The same flight with other gains (a tune's or a sweep's next design): the terms, plan and
        start states are kept."""
        out = PreparedFlight(**{f: getattr(self, f) for f in self.__dataclass_fields__ if f != "design"}, design=design)
        out.__dict__["lane_terms"] = self.lane_terms
        out.__dict__["start_reference"] = self.start_reference
        return out


def simulate(flight: PreparedFlight, **options: Any) -> FlightResult:
    """Fly a prepared flight once: :func:`fly` with one run."""
    return fly(flight, **options)[0]


def fly(flight: PreparedFlight, *, runs: int = 1, wind: np.ndarray | None = None, noise: np.ndarray | None = None,
        record_states: bool = False, record_rotors: bool = False, workspace: Workspace | None = None) -> list[FlightResult]:  # fmt: skip
    """Fly a prepared flight: one :class:`FlightResult` per run.

    runs : the drones flown as ``runs`` copies at once, each its own flight (run r holds drones
        r·n … (r + 1)·n − 1 of ``wind`` and ``noise``), each ending at its own first divergence.
        Drones are flown independently, so a run is bit for bit the flight of its drones alone.
    wind : (n_samples, runs·n, 3) m/s, the wind each drone meets at each sample (``wind.Airflow``),
        interpolated linearly between samples by the nonlinear model and held over each sample
        step by the linear one; None: still air. It acts through ``params.drag``.
    noise : (n_measurements, runs·n, ny): each measurement's noise of an estimator's flight
        (``sensing.measurement_noise``); None: none.
    record_states, record_rotors : also return full states / rotor speeds (memory ∝ output).
    workspace : memory to reuse for the outputs (see :class:`Workspace`); None: fresh arrays.
    """
    f = flight
    n1 = f.n
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise InputError("runs", f"must be a whole number ≥ 1, got {runs!r}")
    n = n1 * runs
    n_samples = f.n_samples
    dt = 1.0 / f.sample_rate
    air = CALM
    if wind is not None:
        air = np.ascontiguousarray(wind, dtype=float)
        if air.shape != (n_samples, n, 3):
            raise InputError("wind", f"needs shape {(n_samples, n, 3)} (samples, drones, 3), got {air.shape}")
    v = NO_NOISE
    est = f.estimator
    if est is not None:
        n_meas = (n_samples - 1) // est.every
        v = np.zeros((max(n_meas, 1), n, len(est.outputs))) if noise is None else np.ascontiguousarray(noise, dtype=float)
        if v.shape[0] < n_meas or v.shape[1:] != (n, len(est.outputs)):
            raise InputError("noise", f"needs shape ({n_meas}, {n}, {len(est.outputs)}) (measurements, drones, outputs), got {v.shape}")
    variant = f.variant
    flags = (variant.flags & ~WIND) | (WIND if wind is not None else 0)  # the wind acts where it is given
    coupled = f.downwash and f.model is Model.NONLINEAR  # the drones step together, each step in the others' wakes
    stepwise = coupled and n1 > IN_LOOP  # in the loop where a run fits in a block, else stepwise (``nonlinear.fly``)
    field_ = None
    if f.downwash and f.model is Model.LINEAR:  # the wakes at the references and hover thrust, as wind
        field_ = f.linear_wakes
        air = np.tile(field_, (1, runs, 1)) if wind is None else air + np.tile(field_, (1, runs, 1))
        flags |= WIND
    TT = f.lane_terms if runs == 1 else np.tile(f.lane_terms, (1, 1, runs))
    course = nonlinear.Course(TT, np.ascontiguousarray(f.terms.freqs, dtype=float), f.schedule,
                              active(f.terms.cos_amp, f.terms.sin_amp, f.schedule.shape[0] + 1), air, float(f.sample_rate), v,
                              np.zeros((n, 3) if coupled else (1, 3)))  # fmt: skip
    s0 = f.start_states if runs == 1 else np.tile(f.start_states, (runs, 1))

    def alloc(shape: tuple[int, ...], name: str) -> np.ndarray:
        return np.empty(shape) if workspace is None else workspace.empty(name, shape)

    out = nonlinear.Out(
        pos=alloc((n_samples, n, 3), "pos"),
        ref=alloc((n_samples, n, 3), "ref"),
        att=alloc((n_samples, n, 3), "att"),
        state=alloc((n_samples, n, 12), "state") if record_states else np.empty((1, 1, 12)),
        rotor=alloc((n_samples, n, 4), "rotor") if record_rotors else np.empty((1, 1, 4)),
        est=alloc((n_samples, n, 12), "est") if record_states and est is not None else np.empty((1, 1, 12)),
        acc=np.zeros((n, layout.N_ACC)),
        wake=alloc((n_samples, n), "wake") if f.downwash else np.empty((1, 1)),
    )
    out.acc[:, layout.ACC_STOPPED] = -1.0
    if field_ is not None:
        out.wake[:] = np.tile(np.linalg.norm(field_, axis=2), (1, runs))
    every = 1 if est is None else est.every
    integ = f.integrator
    if f.model is Model.LINEAR:
        ne = (16 if f.design.integral else 12) + (12 if est is not None else 0)
        e0 = np.zeros((n, ne))
        ref0 = f.start_reference if runs == 1 else np.tile(f.start_reference, (runs, 1, 1))
        _start_errors(s0, ref0, f.params.g, e0)
        steps = f.linear_steps
        references = linear.leaves()

        def fly_linear(j0: int, j1: int) -> None:
            linear.fly(j0, j1, flags, course, f.constants, steps, e0, dt, n_samples, every, out, references)

        fly_blocks: Callable[..., None] = fly_linear

        work = n * n_samples
    else:
        start_err = float(np.max(np.linalg.norm(f.start_reference[:, :3, 0] - f.start_states[:, [0, 2, 4]], axis=1)))
        err_bound = max(1000.0, 10.0 * start_err)
        keep = nonlinear.Keep(np.zeros((layout.N_STATE, n)), np.zeros((layout.N_STATE, n)), np.ones(n),
                              np.zeros((2, wake.AT_ROWS, n if stepwise else 1)))  # fmt: skip
        n_macro = (n_samples - 1 + integ.per_step - 1) // integ.per_step
        segs = np.array(variant.segments, dtype=np.int64)
        flat = (flags & FLAT) != 0
        lv = nonlinear.stepwise_leaves(flat, est is not None) if stepwise else nonlinear.leaves(flat, est is not None, coupled)

        def fly_nonlinear(j0: int, j1: int, order: np.ndarray = NO_ORDER, barrier: int = 0) -> None:
            nonlinear.fly(j0, j1, 0, n_macro, flags, segs, n1, stepwise, course, f.constants, s0, keep, dt, integ.per_step,
                          integ.n_sub, n_samples, every, err_bound, out, order, barrier, lv)  # fmt: skip

        fly_blocks = fly_nonlinear
        work = n * n_samples * 4 // integ.per_step * integ.n_sub
    parallel = _parallel_pays(work, Model(f.model), runs)
    if stepwise:  # the drones step together, each step in the wakes of the drones as they are
        _fly_stepwise(fly_blocks, n, n1, runs, parallel)
    elif parallel:
        _in_chunks(fly_blocks, n, n1 if coupled else 1)
    else:
        fly_blocks(0, n)
    # each run's copies of its drones' columns, on the pool (copying releases Python's lock)
    results = each_beside([(_result, f.model, out, slice(r * n1, (r + 1) * n1), n_samples, f.sample_rate, integ.step, integ.order,
                         f.params, record_states, record_rotors) for r in range(runs)])  # fmt: skip
    if field_ is not None:
        results = [dataclasses.replace(r, message=r.message + LINEAR_WAKES) for r in results]
    return results


def _start_errors(s0: np.ndarray, ref0: np.ndarray, g: float, e0: np.ndarray) -> None:
    """The error states (eqs. 31–34) at the start, e0[:, :12] of states s0 (n, 12) against ref0 (n, 4, 5)."""
    e0[:, 0] = ref0[:, 0, 0] - s0[:, 0]
    e0[:, 1] = ref0[:, 0, 1] - s0[:, 1]
    e0[:, 2] = ref0[:, 0, 2] - g * s0[:, 8]
    e0[:, 3] = ref0[:, 0, 3] - g * s0[:, 9]
    e0[:, 4] = ref0[:, 1, 0] - s0[:, 2]
    e0[:, 5] = ref0[:, 1, 1] - s0[:, 3]
    e0[:, 6] = ref0[:, 1, 2] + g * s0[:, 6]
    e0[:, 7] = ref0[:, 1, 3] + g * s0[:, 7]
    e0[:, 8] = ref0[:, 2, 0] - s0[:, 4]
    e0[:, 9] = ref0[:, 2, 1] - s0[:, 5]
    e0[:, 10] = ref0[:, 3, 0] - s0[:, 10]
    e0[:, 11] = ref0[:, 3, 1] - s0[:, 11]


def _result(model: Model, out: nonlinear.Out, drones: slice, n_samples: int, sample_rate: float, step: float, order: int,
            params: QuadParams, record_states: bool, record_rotors: bool) -> FlightResult:  # fmt: skip
    """The flight of the drones ``drones`` of a loop's outputs (all of them: views of its arrays;
    a run of several: copies), its data ending at its own first divergence."""
    whole = drones.start == 0 and drones.stop == out.acc.shape[0]

    def part(a: np.ndarray, n_valid: int) -> np.ndarray:
        return a[:n_valid] if whole else np.ascontiguousarray(a[:n_valid, drones])

    acc = out.acc[drones]
    stopped = acc[:, layout.ACC_STOPPED]
    diverged = stopped >= 0
    n_valid = n_samples
    status, message, diverged_at = "ok", "flight completed", None
    bad: tuple[int, ...] = ()
    if diverged.any():
        first = int(stopped[diverged].min())
        # the sample `first` itself was not reached: keep samples [0, first)
        n_valid = max(1, first)
        bad = tuple(int(j) for j in np.flatnonzero(diverged & (stopped == first)))
        diverged_at = first / sample_rate  # s: the divergence happened within the step before
        status = "diverged"
        names = ", ".join(f"#{j}" for j in bad[:5]) + ("…" if len(bad) > 5 else "")
        message = (
            f"drone {names} diverged near t = {diverged_at:.2f} s (tilt past 90°, Euler "
            f"singularity or runaway error); data end at t = {(n_valid - 1) / sample_rate:.2f} s"
        )
    t = np.arange(n_valid) / sample_rate  # on the sample grid, correctly rounded (0.7, not 0.7000000000000001)
    flown = np.where(diverged, stopped, n_samples)  # samples each drone itself flew
    tilt, tilt_sample = acc[:, layout.ACC_TILT].copy(), acc[:, layout.ACC_TILT_SAMPLE].copy()
    if n_valid < n_samples:  # after a divergence the data end: no time past their end is reported
        att = part(out.att, n_valid)
        tilts = tilt_angles(att)
        tilt_sample = np.argmax(tilts, axis=0).astype(float)
        tilt = tilts.max(axis=0)
    return FlightResult(
        model=model,
        status=status,
        message=message,
        t=t,
        positions=part(out.pos, n_valid),
        attitudes=part(out.att, n_valid),
        references=part(out.ref, n_valid),
        states=part(out.state, n_valid) if record_states else None,
        rotor_speeds=part(out.rotor, n_valid) if record_rotors else None,
        estimates=part(out.est, n_valid) if out.est.shape[0] > 1 else None,
        max_tilt=tilt,
        max_tilt_time=tilt_sample / sample_rate,
        max_rotor_speed=np.sqrt(acc[:, layout.ACC_TOP_W2]),
        saturated_fraction=acc[:, layout.ACC_SATURATED] / np.maximum(flown, 1),
        rotor_limit=params.omega_limit,
        step=step,
        order=order,
        sample_rate=float(sample_rate),
        diverged_at=diverged_at,
        diverged_drones=bad,
        wake_speeds=part(out.wake, n_valid) if out.wake.shape[0] > 1 else None,
    )
