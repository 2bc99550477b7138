"""Simulators of a whole formation: the thesis's linear model and the full nonlinear model.

Both run in compiled loops (``_loops``, built from the pieces in ``_kernels``): Python runs
once per flight (and once per drone to form the linear model's start errors), never per time
step. The result is a :class:`FlightResult`; a flight that diverges is a result
with ``status == "diverged"`` whose arrays stop at the last good sample (never NaN).
"""

from __future__ import annotations

import enum
import math
import os
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _kernels, _lanes, _loops
from .controller import FEEDFORWARDS, ControllerDesign
from .errors import InputError
from .model import physics_vector
from .params import QuadParams
from .sensing import EstimatorDesign, augmented_step
from .tracks import TrackTerms, evaluate

MAX_STEP = 0.04  # s, largest fixed RK4 step of the nonlinear simulator
STEP_TIMES_POLE = 0.1  # h · max|p| ≤ this keeps RK4 far inside its accuracy region
# h · max|p| ≤ this: a 3-stage third-order step (Kutta's) errs per second no more than RK4 at the bound,
# (h p)³/24 · p ≤ (0.1)⁴/120 · p (the methods' leading error terms on ẏ = p y); taken where an
# estimator's measurements force steps that much shorter than accuracy asks (a measurement each
# 10 ms against the 40 ms step: 3 right-hand sides a sample instead of 4)
RK3_STEP_TIMES_POLE = (24.0 * STEP_TIMES_POLE**4 / 120.0) ** (1.0 / 3.0)  # 0.0271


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

    def saturated(self) -> np.ndarray | None:
        """(n_t, n): a rotor at 0 or ω_max (the speeds are recorded clipped, so a command outside
        [0, ω_max] shows so); None without recorded rotor speeds."""
        if self.rotor_speeds is None:
            return None
        top = np.sqrt(self.rotor_limit * self.rotor_limit)  # as the loops clip: sqrt(min(ω², ω_max²))
        return ((self.rotor_speeds >= top) | (self.rotor_speeds <= 0.0)).any(axis=2)

    def tracking_error(self) -> np.ndarray:
        """Per-drone position error norm ‖r − p‖ over time, (n_t, n), m (computed once:
        metrics, the API payload and the GUI plot all read it)."""
        if not self._error:
            err = np.empty(self.positions.shape[:2])
            _loops.error_norms(self.references, self.positions, err)
            err.flags.writeable = False
            self._error.append(err)
        return self._error[0]


def tilt_angles(attitudes: np.ndarray) -> np.ndarray:
    """Tilt from level (rad) of attitudes (…, 3) as (φ, θ, ψ): acos(cos φ cos θ)."""
    return np.arccos(np.clip(np.cos(attitudes[..., 0]) * np.cos(attitudes[..., 1]), -1.0, 1.0))


def fastest_rate(design: ControllerDesign, terms: TrackTerms, shortest_blend: float | None = None) -> float:
    """The fastest rate (1/s) the nonlinear integrator must follow: max(|p|, 2 max ω_k, 2π / shortest blend)."""
    rates = [design.fastest_rate]
    if terms.freqs.size:
        rates.append(2.0 * float(np.max(np.abs(terms.freqs))))
    if shortest_blend is not None:
        rates.append(2.0 * math.pi / shortest_blend)
    return max(rates)


def integrator_step(design: ControllerDesign, terms: TrackTerms, sample_step: float, shortest_blend: float | None = None) -> tuple[float, int, int]:
    """The nonlinear RK4 step h (s), samples per macro step, and RK4 steps per macro step.

    h ≤ 0.04 s and h·max(|p|, 2 max ω_k) ≤ 0.1, with p the poles and ω_k the track's
    frequencies (twice the largest, for the harmonics the references carry), and for a planned
    flight 2π over its shortest blend (s), whose smooth step varies on that scale. Where that allows
    a step longer than the sample step, h is a whole number of samples and the samples between
    are Hermite-interpolated; otherwise one sample step is split into n_sub RK4 steps. A test
    shows the result agrees with a tight-tolerance ``solve_ivp`` reference.
    """
    h_max = min(MAX_STEP, STEP_TIMES_POLE / fastest_rate(design, terms, shortest_blend))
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


def planned(refs: _kernels.Refs, t: np.ndarray) -> np.ndarray:
    """A planned flight's references at times ``t`` (s): (n_t, n, 4, 5), as :func:`tracks.evaluate`."""
    t = np.ascontiguousarray(np.atleast_1d(t), dtype=float)
    n = refs.plag.shape[0] // (refs.sched.shape[0] + 1)
    out = np.empty((t.shape[0], n, 4, 5))
    _kernels.planned_grid(refs.poly, refs.cos_amp, refs.sin_amp, refs.freqs, refs.plag, refs.sched, t, out)
    return out


# below these, waking threads costs more than it saves: the linear loop's drone-samples (its blocks
# vectorise over drones: 21 drones x 3,001 samples took 8.5 ms in 4 chunks against 6.1 ms in one),
# the nonlinear loop's RK4 stages x drone-samples (21 x 3,001 at 4 samples a step: 15.0 ms against 20.7;
# 11 drones 10.0 against 11.3; with a Kalman filter at every sample 42.7 against 63.0; same minutes)
PARALLEL_MIN_WORK = {"linear": 400_000, "nonlinear": 30_000}
THREADS = os.cpu_count() or 1
PARALLEL = os.environ.get("QUADCORE_PARALLEL", "1") != "0" and THREADS > 1
# an estimator's flight with a step a sample flies in blocks of drones vectorised over them
# (``_lanes``: the same flights to rounding); False: the scalar loop (the tests compare the two)
LANES = True
CHUNKS = 2 * THREADS  # drone chunks handed to the threads (20 runs x 21 drones: 4 chunks 400-420 ms, 16 chunks 450-530 ms)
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


def _in_chunks(fly: Callable[[int, int], None], n: int, chunks: int = CHUNKS) -> None:
    """``fly(j0, j1)`` over chunks of the n drones on a pool of threads, one per core: the compiled
    loops release Python's lock, so the chunks run in parallel (nothing to compile, unlike numba's
    parallel loops; their threading layer also had to be thread-safe, as the API and the designer
    fly from several threads)."""
    pool = _the_pool()
    chunks = min(n, chunks)
    for job in [pool.submit(fly, c * n // chunks, (c + 1) * n // chunks) for c in range(chunks)]:
        job.result()


def _check_run(duration: float, sample_rate: float) -> int:
    for name, v in (("duration", duration), ("sample_rate", sample_rate)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise InputError(name, f"must be a finite number > 0, got {v!r}")
    n_samples = int(round(duration * sample_rate)) + 1
    if n_samples < 2:
        raise InputError("sample_rate", "duration × sample_rate must give at least 2 samples")
    return n_samples


def simulate(**kwargs: Any) -> FlightResult:
    """Fly n drones with the same controller, each on its own reference: :func:`simulate_runs`
    with one run (the same keyword parameters but ``runs``)."""
    return simulate_runs(**kwargs)[0]


def simulate_runs(
    *,
    model: Model | str,
    params: QuadParams,
    design: ControllerDesign,
    terms: TrackTerms,
    lag: np.ndarray,
    start_states: np.ndarray,
    duration: float,
    sample_rate: float,
    record_states: bool = False,
    record_rotors: bool = False,
    design_params: QuadParams | None = None,
    feedforward: str = "hover",
    workspace: Workspace | None = None,
    schedule: np.ndarray | None = None,
    wind: np.ndarray | None = None,
    runs: int = 1,
    estimator: EstimatorDesign | None = None,
    noise: np.ndarray | None = None,
) -> list[FlightResult]:
    """Fly n drones with the same controller, each on its own reference.

    Parameters
    ----------
    model : ``"linear"`` (exact solution of the thesis's hover model) or ``"nonlinear"``
        (Newton–Euler with rotor saturation, fixed-step RK4).
    terms, lag : the drones' reference terms and time lags (n,), s (see ``tracks``).
    start_states : (n, 12) states at t = 0.
    duration : s; sample_rate : Hz. Samples at k / sample_rate, k = 0 … duration·rate.
    record_states, record_rotors : also return full states / rotor speeds (memory ∝ output).
    design_params : the parameters the controller was designed for (its feedforward, error
        states and mixer); None: ``params``, the drone flown.
    feedforward : ``"hover"`` (the thesis's) or ``"flat"`` (exact for the nonlinear model; the
        linear model's hover feedforward is already exact for it).
    workspace : memory to reuse for the outputs (see :class:`Workspace`); None: fresh arrays.
    schedule : a planned flight's blends (P − 1, 2), start and duration in s (``plan.Plan``):
        then ``terms`` and ``lag`` hold P phases, phase p of drone j in row p·n + j.
    wind : (n_samples, n, 3) m/s, the wind each drone meets at each sample (``wind.wind_at``),
        interpolated linearly between samples by the nonlinear model and held over each sample
        step by the linear one; None: still air. It acts through ``params.drag``.
    runs : the drones are ``runs`` groups flown at once (the runs of a scenario: run r holds drones
        r·n/runs … (r + 1)·n/runs − 1 of every array), each its own flight: the result per run,
        each ending at its own first divergence. Drones are flown independently, so a run is
        bit for bit the flight of its drones alone.
    estimator, noise : a state estimator (``sensing.design_estimator``, for the controller's
        design parameters) and each measurement's noise (n_measurements, n, ny)
        (``sensing.measurement_noise``): the controller feeds back the estimate; None: the true state.
    """
    model = Model(model)
    n_samples = _check_run(duration, sample_rate)
    dt = 1.0 / sample_rate
    rows = terms.poly.shape[0]
    phases = 1 if schedule is None else schedule.shape[0] + 1
    n = rows // phases
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1 or n % runs:
        raise InputError("runs", f"must be a whole number ≥ 1 that divides the {n} drones, got {runs!r}")
    s0 = np.ascontiguousarray(start_states, dtype=float).reshape(n, 12)
    lag = np.ascontiguousarray(lag, dtype=float).reshape(rows)
    air = _kernels.CALM
    if wind is not None:
        air = np.ascontiguousarray(wind, dtype=float)
        if air.shape != (n_samples, n, 3):
            raise InputError("wind", f"needs shape {(n_samples, n, 3)} (samples, drones, 3), got {air.shape}")
    if schedule is None:
        refs = _kernels.Refs(terms.poly, terms.cos_amp, terms.sin_amp, terms.freqs, lag, lag, _kernels.OFF, air, float(sample_rate))
    else:
        sched = np.ascontiguousarray(schedule, dtype=float).reshape(phases - 1, 2)
        refs = _kernels.Refs(terms.poly, terms.cos_amp, terms.sin_amp, terms.freqs, np.zeros(n), lag, sched, air, float(sample_rate))
    cparams = params if design_params is None else design_params
    if feedforward not in FEEDFORWARDS:
        raise InputError("controller.feedforward", f"unknown value {feedforward!r}; allowed: {list(FEEDFORWARDS)}")
    if model is Model.LINEAR and cparams != params:
        raise InputError("controller.design_params", "differs from params: the linear model flies the drone the "
                                                     "controller was designed for; choose the nonlinear model to fly another")  # fmt: skip
    law = _kernels.Law(design.gain_vector, physics_vector(params), params.mixer(), cparams.mixer_inverse(),
                       physics_vector(cparams), _kernels.ON if design.integral else _kernels.OFF,
                       _kernels.ON if feedforward == "flat" and model is Model.NONLINEAR else _kernels.OFF,
                       params.drag_rates)  # fmt: skip
    if estimator is not None:
        n_meas = (n_samples - 1) // estimator.every
        v = np.zeros((max(n_meas, 1), n, len(estimator.outputs))) if noise is None else np.ascontiguousarray(noise, dtype=float)
        if v.shape[0] < n_meas or v.shape[1:] != (n, len(estimator.outputs)):
            raise InputError("noise", f"needs shape ({n_meas}, {n}, {len(estimator.outputs)}) (measurements, drones, outputs), got {v.shape}")
        refs = refs._replace(noise=v)
        jump, mgain = estimator.error_jump()
        law = law._replace(est=_kernels.ON if model is Model.NONLINEAR else _kernels.OFF, est_gain=estimator.gain,
                           est_idx=np.array(estimator.outputs, dtype=np.int64), est_every=estimator.every,
                           est_jump=jump, est_mgain=mgain, cdrag=cparams.drag_rates)
    ns = 16 if design.integral else 12
    if design.integral:  # the error integrals start at zero
        s0 = np.concatenate([s0, np.zeros((n, 4))], axis=1)

    def alloc(shape: tuple[int, ...], name: str) -> np.ndarray:
        return np.empty(shape) if workspace is None else workspace.empty(name, shape)

    out = _kernels.Outputs(
        pos=alloc((n_samples, n, 3), "pos"),
        ref=alloc((n_samples, n, 3), "ref"),
        att=alloc((n_samples, n, 3), "att"),
        state=alloc((n_samples, n, 12), "state") if record_states else np.empty((1, 1, 12)),
        rotor=alloc((n_samples, n, 4), "rotor") if record_rotors else np.empty((1, 1, 4)),
        acc=np.zeros((n, _kernels.N_ACC)),
        est=alloc((n_samples, n, 12), "est") if record_states and estimator is not None else np.empty((1, 1, 12)),
    )
    ref0 = evaluate(terms, np.zeros(1), lag)[0] if schedule is None else planned(refs, np.zeros(1))[0]  # (n, 4, 5) at t = 0

    if model is Model.LINEAR:
        e0 = np.zeros((n, ns))
        # the start errors by the kernel's own Python, over all drones at once (rows are drones'
        # columns; the same IEEE operations, bit for bit, and nothing to compile on a first start)
        _kernels.errors_from_state.py_func(s0[:, :12].T, ref0.transpose(1, 2, 0), params.g, e0.T)
        if estimator is not None:  # the estimation errors η = e − ê join the errors (zero at the start)
            phi, gam, blocks = augmented_step(design, estimator, params, dt)
            e0 = np.concatenate([e0, np.zeros((n, 12))], axis=1)
        elif any(params.drag):
            phi, gam = design.air_step(dt, params.drag_rates)
            blocks = design.chain_blocks()
        else:
            phi, gam = design.transition_matrix(dt), np.zeros((1, 3))
            blocks = design.chain_blocks()

        def fly_linear(j0: int, j1: int) -> None:
            for b0 in range(j0, j1, _loops.BLOCK):  # blocks looped here: a compiled loop over them re-optimised the block (1.5 s)
                _loops.linear_block(b0, min(b0 + _loops.BLOCK, j1), refs, law, e0, phi, gam, blocks, dt, n_samples, out)

        if _parallel_pays(n * n_samples, model, runs):
            _in_chunks(fly_linear, n)
        else:
            fly_linear(0, n)
        step, order = dt, 0
    else:
        shortest = None if schedule is None else float(np.min(refs.sched[:, 1]))
        step, per_step, n_sub = integrator_step(design, terms, dt, shortest)
        order = 4
        if estimator is not None:  # the estimate jumps at measurements: macro steps end on them
            s0 = np.concatenate([s0, s0[:, :12]], axis=1)  # x̂(0): the true start
            if per_step > 1:
                per_step = max(d for d in range(1, per_step + 1) if estimator.every % d == 0)
                step = per_step * dt
            if per_step == 1 and step * fastest_rate(design, terms, shortest) <= RK3_STEP_TIMES_POLE:
                order = 3
                law = law._replace(est=np.full((1, 1), 3.0))
        start_err = float(np.max(np.linalg.norm(ref0[:, :3, 0] - s0[:, [0, 2, 4]], axis=1)))
        err_bound = max(1000.0, 10.0 * start_err)
        lanes = estimator is not None and per_step == 1 and n_sub == 1 and feedforward != "flat" and LANES
        if lanes:

            def fly(j0: int, j1: int) -> None:  # in blocks of at most LANES drones, as even as may be
                blocks = -(-(j1 - j0) // _lanes.LANES)
                for b in range(blocks):
                    b0, b1 = j0 + b * (j1 - j0) // blocks, j0 + (b + 1) * (j1 - j0) // blocks
                    _lanes.estimator_block(b0, b1, refs, law, s0, dt, n_samples, err_bound, out)
        else:

            def fly(j0: int, j1: int) -> None:
                _loops.nonlinear_range(j0, j1, refs, law, s0, dt, per_step, n_sub, n_samples, err_bound, out)

        if _parallel_pays(n * n_samples * 4 // per_step, model, runs):
            # the lanes in one chunk a thread: their blocks vectorise over its drones (21 drones x 30 s,
            # Kalman 100 Hz: 60 ms in 2 chunks, 70-73 ms in 4; the scalar loop 75 ms either way)
            _in_chunks(fly, n, THREADS if lanes else CHUNKS)
        else:
            fly(0, n)

    each = n // runs
    # each run's copies of its drones' columns, on the pool (copying releases Python's lock)
    return each_beside([(_result, model, out, slice(r * each, (r + 1) * each), n_samples, sample_rate, step, order, params,
                         record_states, record_rotors) for r in range(runs)])  # fmt: skip


def _result(model: Model, out: _kernels.Outputs, drones: slice, n_samples: int, sample_rate: float, step: float, order: int,
            params: QuadParams, record_states: bool, record_rotors: bool) -> FlightResult:  # fmt: skip
    """The flight of the drones ``drones`` of a loop's outputs (all of them: views of its arrays;
    a run of several: copies), its data ending at its own first divergence."""
    whole = drones.start == 0 and drones.stop == out.acc.shape[0]

    def part(a: np.ndarray, n_valid: int) -> np.ndarray:
        return a[:n_valid] if whole else np.ascontiguousarray(a[:n_valid, drones])

    acc = out.acc[drones]
    stopped = acc[:, _kernels.ACC_STOPPED]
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
    tilt, tilt_sample = acc[:, _kernels.ACC_TILT].copy(), acc[:, _kernels.ACC_TILT_SAMPLE].copy()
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
        max_rotor_speed=np.sqrt(acc[:, _kernels.ACC_TOP_W2]),
        saturated_fraction=acc[:, _kernels.ACC_SATURATED] / np.maximum(flown, 1),
        rotor_limit=params.omega_limit,
        step=step,
        order=order,
        sample_rate=float(sample_rate),
        diverged_at=diverged_at,
        diverged_drones=bad,
    )
