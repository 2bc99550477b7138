"""Flight metrics: tracking error, settling, separation, tilt, rotor saturation, warnings."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .engine import separation
from .fields import CUSTOM, Spec, declare, dump, validate, vector
from .simulate import FlightResult

SEMI_AXIS = Spec(kind="number", doc="semi-axis of the safety ellipsoid", unit="m", min=0.0, max=100.0, min_exclusive=True)


@dataclass(frozen=True)
class Limits:
    """Safety limits a flight is judged by."""

    safety_distance: float = declare(0.5, unit="m", doc="smallest allowed distance between two drones", min=0.0, max=100.0,
                                     label="Safety distance", ui=(0.0, 3.0, 0.05))  # fmt: skip
    tilt_limit: float = declare(30.0, unit="deg", doc="largest allowed tilt from level", min=1.0, max=90.0,
                                label="Tilt limit", ui=(5.0, 90.0, 1.0))  # fmt: skip
    settle_tolerance: float = declare(0.05, unit="m", doc="tracking error counted as settled", min=1e-9, max=100.0,
                                      label="Settle tolerance", ui=(0.01, 1.0, 0.01))  # fmt: skip
    safety_ellipsoid: tuple[float, float, float] | None = declare(
        None, kind=CUSTOM, nullable=True, unit="m", custom=vector(SEMI_AXIS, ("rx", "ry", "rz"), nullable=True), label="Safety ellipsoid",
        doc="the safety check shaped like the air: two drones are too close when ‖diag(1/rx, 1/ry, 1/rz)(p_i − p_j)‖ < 1 "
            "(taller than wide keeps a drone out of the wake of the one above; null: the sphere of safety_distance)")  # fmt: skip

    def __post_init__(self) -> None:
        validate(self, "limits.")

    def to_dict(self) -> dict[str, float]:
        """The JSON form; the ellipsoid only where it is set (a file keeps its form)."""
        out = dump(self)
        if out["safety_ellipsoid"] is None:
            del out["safety_ellipsoid"]
        return out

    @property
    def bound(self) -> float:
        """The least allowed value of :meth:`safety_check`'s measure: the safety distance (m), or 1 (the ellipsoid's surface)."""
        return self.safety_distance if self.safety_ellipsoid is None else 1.0

    def words(self) -> str:
        """The check in words: "0.5 m" or "the safety ellipsoid [0.3, 0.3, 0.8] m"."""
        if self.safety_ellipsoid is None:
            return f"{self.safety_distance:g} m"
        return "the safety ellipsoid [" + ", ".join(f"{r:g}" for r in self.safety_ellipsoid) + "] m"

    def safety_check(self, positions: np.ndarray, n_valid: int | None = None) -> tuple[float, int, int, int, np.ndarray]:
        """The closest approach by the check's measure over samples 0 … n_valid − 1 of ``positions``
        (n_t, n, 3): the distance (m) with the sphere, ‖diag(1/r)(p_i − p_j)‖ with the ellipsoid;
        its sample and pair (i < j), and each drone's first sample closer than :attr:`bound` to
        another (−1: never), ``separation.min_separation`` in the frame where the check is a sphere."""
        n_t, n = positions.shape[:2]
        close = np.empty(n, dtype=np.int64)
        pos = np.ascontiguousarray(positions if n_valid is None else positions[:n_valid], dtype=np.float64)
        if self.safety_ellipsoid is not None:
            pos = pos / np.asarray(self.safety_ellipsoid)
        d, k, i, j = separation.min_separation(pos, pos.shape[0], float(self.bound), close)
        return float(d), int(k), int(i), int(j), close


WARNING_CODES: dict[str, str] = {
    "diverged": "a drone diverged: the data end there",
    "separation": "two drones came within the safety distance (or inside limits.safety_ellipsoid)",
    "tilt": "a drone tilted past the tilt limit",
    "saturation": "a rotor command left [0, ω_max]",
    "ground": "a drone went below the ground",
    "not_settled": "a drone still misses its reference at the end",
    "transition": "two drones came within the safety distance during a take-off, formation change or landing",
    "plan_separation": "the planned paths themselves bring two drones within the safety distance: no controller can fix that",
    "runs": "in some of the runs (turbulence and noise seeds) two drones came within the safety distance, or a run diverged",
    "still_air": "a wind or downwash is set but params.drag is zero: the air exerts no force on the thesis's model",
    "not_modelled": "an option the chosen model does not fly (ground effect on the linear model)",
    "cone": "the controller's poles leave the cone of controller.cone_angle: less damped than the design asks (a note, not a limit)",
}
"""The registry of warning codes → meaning (the GUI and the API read it)."""


@dataclass(frozen=True)
class FlightWarning:
    """One plain-language warning a GUI can show as it is. ``drones`` are indices."""

    code: str  # a key of WARNING_CODES
    message: str
    drones: tuple[int, ...] = ()
    time: float | None = None  # s: the moment that shows it (the closest approach, the worst tilt, …); None: no one moment


BESIDE_SAMPLES = 3_000_000  # coordinates (n_t × n × 3) from which the planned paths are checked in a thread beside the flown ones
SAFETY_CODES = ("diverged", "separation", "transition", "tilt", "saturation", "ground", "plan_separation", "runs")
"""The warnings that make a flight unsafe to fly (the others are notes: not settled, still air, not modelled)."""


@dataclass(frozen=True)
class TransitionCheck:
    """The closest approach of two drones during one blend of a plan (a take-off, a formation
    change or a landing) on the flown paths. ``pair`` and ``time`` (s) None for one drone."""

    kind: str  # "takeoff" | "change" | "landing"
    index: int
    name: str
    start: float
    end: float
    min_separation: float | None
    pair: tuple[int, int] | None
    time: float | None
    safe: bool  # flown to its end with no two drones within the safety distance
    flown: bool  # False where the data end (a divergence) before the blend does


@dataclass(frozen=True)
class FlightMetrics:
    """What a designer reads off a flight. Times in s, distances in m, angles in degrees."""

    status: str
    settling_time: float | None  # s, when every drone's error stays below the tolerance; None: never
    settling_times: np.ndarray = field(repr=False)  # (n,), s; inf where a drone never settles
    steady_error: float = 0.0  # m, largest error over the last 10 % of the flight
    final_error: float = 0.0  # m, largest error at the last sample
    min_separation: float | None = None  # m; None for one drone
    min_separation_pair: tuple[int, int] | None = None
    min_separation_time: float | None = None  # s
    too_close: tuple[int, ...] = ()  # drones that came within the safety distance
    max_tilt: float = 0.0  # deg
    max_tilt_drone: int = 0
    max_tilt_time: float = 0.0  # s
    max_rotor_speed: float = 0.0  # rad/s, largest commanded
    rotor_limit: float = 0.0  # rad/s
    saturated_fraction: float = 0.0  # largest share of samples in saturation of any drone
    saturated_drones: tuple[int, ...] = ()
    warnings: tuple[FlightWarning, ...] = ()
    transitions: tuple[TransitionCheck, ...] = ()
    # with limits.safety_ellipsoid: the least ‖diag(1/r)(p_i − p_j)‖ over the flight (< 1: too close), its pair and time
    min_clearance: float | None = None
    clearance_pair: tuple[int, int] | None = None
    clearance_time: float | None = None
    # the planned paths' closest approach over the whole plan (flown or not): m, pair, s, and whether it
    # breaks the limits' check (the sphere or the ellipsoid); None for one drone
    planned_min_separation: float | None = None
    planned_separation_pair: tuple[int, int] | None = None
    planned_separation_time: float | None = None
    plan_breaks: bool = False


def _count(n: int, noun: str = "drone") -> str:
    """"1 drone", "3 drones"."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _apostrophe(n: int) -> str:
    return "'s" if n == 1 else "'"


def _names(drones: tuple[int, ...] | list[int], limit: int = 8) -> str:
    shown = ", ".join(f"#{d}" for d in list(drones)[:limit])
    return shown + (f" and {len(drones) - limit} more" if len(drones) > limit else "")


def within_safety(positions: np.ndarray, limits: Limits) -> np.ndarray:
    """(n,) bool: which drones are too close to another by the limits' check at ``positions`` (n, 3), m
    (the flight's separation sweep on one sample)."""
    return limits.safety_check(positions[None])[4] >= 0


def above_words(positions: np.ndarray, i: int, j: int) -> str:
    """How two drones at ``positions`` (n, 3) stood: "#3 0.42 m above #5, 0.05 m apart horizontally"."""
    d = positions[i] - positions[j]
    hi, lo = (i, j) if d[2] >= 0 else (j, i)
    return f"#{hi} {abs(d[2]):.2f} m above #{lo}, {math.hypot(d[0], d[1]):.2f} m apart horizontally"


def transition_checks(result: FlightResult, windows: tuple, limits: Limits) -> tuple[TransitionCheck, ...]:
    """The closest approach during each blend ``windows`` (``plan.Window``) of a planned flight, by
    the limits' check (``min_separation``: the pair's distance, m)."""
    out = []
    n = result.positions.shape[1]
    for w in windows:
        k0, k1 = result.window(w.start, w.end)
        d, k, i, j = (math.inf, -1, -1, -1)
        if k1 > k0 and n > 1:
            d, k, i, j, _close = limits.safety_check(result.positions[k0:k1])
        has = math.isfinite(d)
        flown = bool(k1 > k0 and w.end <= result.t[-1] + 1e-9)
        dist = d if not has or limits.safety_ellipsoid is None else float(np.linalg.norm(result.positions[k0 + k, i] - result.positions[k0 + k, j]))
        out.append(TransitionCheck(kind=w.kind, index=w.index, name=w.name, start=w.start, end=w.end,
                                   min_separation=float(dist) if has else None, pair=(int(i), int(j)) if has else None,
                                   time=float((k0 + k) / result.sample_rate) if has else None,
                                   safe=flown and not (has and d < limits.bound), flown=flown))  # fmt: skip
    return tuple(out)


def planned_separation(planned: np.ndarray, limits: Limits, sample_rate: float) -> tuple[float, tuple[int, int], float, bool] | None:
    """The planned paths' closest approach, ``planned`` (n_t, n, 3) m the reference positions on the
    sample grid: the pair's distance (m), the pair, the time (s) and whether it breaks the limits'
    check (with the ellipsoid: the pair deepest inside it). None for one drone."""
    if planned.shape[1] < 2:
        return None
    d, k, i, j, _close = limits.safety_check(planned)
    dist = d if limits.safety_ellipsoid is None else float(np.linalg.norm(planned[k, i] - planned[k, j]))
    return float(dist), (int(i), int(j)), k / sample_rate, bool(d < limits.bound)


def flight_metrics(result: FlightResult, limits: Limits | None = None, *, windows: tuple = (),
                   planned: np.ndarray | None = None) -> FlightMetrics:  # fmt: skip
    """Metrics and warnings of a flight (drone 0 is the leader); ``windows`` the blends of a
    planned flight (``plan.Window``), each checked for the closest approach on the flown paths;
    ``planned`` (n_samples, n, 3) m the planned positions over the whole flight (None: the
    references recorded, which end where a diverged flight does)."""
    limits = limits or Limits()
    plan = result.references if planned is None else planned
    plan_out: list[tuple[float, tuple[int, int], float, bool] | None] = []  # beside the flown paths' check: a thread for a big flight
    beside = threading.Thread(target=lambda: plan_out.append(planned_separation(plan, limits, result.sample_rate)), daemon=True)
    if plan.size >= BESIDE_SAMPLES:
        beside.start()
    else:
        beside.run()
    t = result.t  # on the sample grid: k / sample_rate
    err = result.tracking_error()  # (n_t, n)
    n_t, n = err.shape

    above = err > limits.settle_tolerance
    last_above = np.where(above.any(axis=0), n_t - 1 - np.argmax(above[::-1], axis=0), -1)
    settled = ~above[-1] if result.success else np.zeros(n, dtype=bool)
    settling = np.where(settled, (last_above + 1) / result.sample_rate, np.inf)
    settling_time = float(settling.max()) if np.all(np.isfinite(settling)) else None

    tail = max(1, n_t // 10)
    steady = float(err[-tail:].max())
    final = float(err[-1].max())

    close = np.empty(n, dtype=np.int64)
    d, k, i, j = separation.min_separation(
        np.ascontiguousarray(result.positions), n_t, float(limits.safety_distance), close
    )
    ellipsoid = limits.safety_ellipsoid is not None
    de, ke, ie, je = math.inf, 0, 0, 0
    if ellipsoid:  # the check in the ellipsoid's measure; the closest pair above stays the one in metres
        de, ke, ie, je, close = limits.safety_check(result.positions)
    too_close = tuple(int(q) for q in np.flatnonzero(close >= 0))
    if beside.ident is not None:
        beside.join()
    (plan_sep,) = plan_out
    has_pair = n > 1 and math.isfinite(d)
    where = 0.5 * (result.positions[k, i] + result.positions[k, j]) if has_pair else np.zeros(3)

    tilt_deg = np.degrees(result.max_tilt)
    worst = int(np.argmax(tilt_deg))
    sat_drones = tuple(int(q) for q in np.flatnonzero(result.saturated_fraction > 0))

    warnings: list[FlightWarning] = []
    if result.status == "diverged":
        warnings.append(FlightWarning("diverged", result.message, result.diverged_drones, result.diverged_at))
    if too_close and ellipsoid:
        mid = 0.5 * (result.positions[ke, ie] + result.positions[ke, je])
        warnings.append(FlightWarning(
            "separation",
            f"{_count(len(too_close))} came inside {limits.words()} of another (deepest: #{ie} and #{je} at t = {t[ke]:.2f} s, "
            f"{de:.2f} of the way out: {above_words(result.positions[ke], ie, je)}): {_names(too_close)}; they met near "
            f"({mid[0]:.2f}, {mid[1]:.2f}, {mid[2]:.2f}) m.",
            too_close, float(t[ke]),
        ))  # fmt: skip
    elif too_close:
        warnings.append(
            FlightWarning(
                "separation",
                f"{_count(len(too_close))} came closer than {limits.safety_distance:g} m "
                f"(closest: #{i} and #{j}, {d:.3f} m at t = {t[k]:.2f} s): {_names(too_close)}; "
                f"they met near ({where[0]:.2f}, {where[1]:.2f}, {where[2]:.2f}) m.",
                too_close,
                float(t[k]),
            )
        )
    tilted = tuple(int(q) for q in np.flatnonzero(tilt_deg > limits.tilt_limit))
    if tilted:
        warnings.append(
            FlightWarning(
                "tilt",
                f"{_count(len(tilted))} tilted past {limits.tilt_limit:g}° (worst #{worst}: "
                f"{tilt_deg[worst]:.1f}° at t = {result.max_tilt_time[worst]:.2f} s): {_names(tilted)}",
                tilted,
                float(result.max_tilt_time[worst]),
            )
        )
    if sat_drones:
        saturated = result.saturated()
        sat_time = None
        if saturated is not None:  # the first sample the most saturated drone's rotors hit a limit
            most = int(np.argmax(result.saturated_fraction))
            hits = np.flatnonzero(saturated[:, most])
            sat_time = float(t[hits[0]]) if hits.size else None
        verb = "saturated" if result.model.value == "nonlinear" else "would saturate (the linear model ignores the limit)"
        warnings.append(
            FlightWarning(
                "saturation",
                f"{_count(len(sat_drones))}{_apostrophe(len(sat_drones))} rotors {verb}: commanded up to "
                f"{result.max_rotor_speed.max():.0f} rad/s, limit {result.rotor_limit:.0f} rad/s, "
                f"{100 * result.saturated_fraction.max():.1f} % of the time at worst: {_names(sat_drones)}",
                sat_drones,
                sat_time,
            )
        )
    low = result.positions[1:, :, 2].min(axis=0) < -0.01 if n_t > 1 else np.zeros(n, dtype=bool)
    ground = tuple(int(q) for q in np.flatnonzero(low))
    if ground:
        k_low = int(np.argmin(result.positions[1:, :, 2].min(axis=1))) + 1
        warnings.append(FlightWarning("ground", f"{_count(len(ground))} went below the ground (z < 0): {_names(ground)}", ground,
                                      float(t[k_low])))  # fmt: skip
    transitions = transition_checks(result, windows, limits)
    for tc in transitions:
        if tc.flown and not tc.safe and tc.pair is not None:
            how = ""
            if ellipsoid and tc.time is not None:
                how = f" ({above_words(result.positions[int(round(tc.time * result.sample_rate))], *tc.pair)})"
            warnings.append(FlightWarning(
                "transition",
                f"during {tc.name} ({tc.start:g}-{tc.end:g} s) #{tc.pair[0]} and #{tc.pair[1]} came within "
                f"{limits.words()}: {tc.min_separation:.3f} m at t = {tc.time:.2f} s{how}",
                tc.pair, tc.time,
            ))  # fmt: skip
    unsettled = tuple(int(q) for q in np.flatnonzero(~np.isfinite(settling)))
    if result.success and unsettled:
        warnings.append(
            FlightWarning(
                "not_settled",
                f"{_count(len(unsettled))} still miss their reference by more than "
                f"{limits.settle_tolerance:g} m at the end (worst {final:.3f} m): {_names(unsettled)}",
                unsettled,
                float(t[-1]),
            )
        )

    return FlightMetrics(
        status=result.status,
        settling_time=settling_time,
        settling_times=settling,
        steady_error=steady,
        final_error=final,
        min_separation=float(d) if has_pair else None,
        min_separation_pair=(int(i), int(j)) if has_pair else None,
        min_separation_time=float(t[k]) if has_pair else None,
        too_close=too_close,
        max_tilt=float(tilt_deg[worst]),
        max_tilt_drone=worst,
        max_tilt_time=float(result.max_tilt_time[worst]),
        max_rotor_speed=float(result.max_rotor_speed.max()),
        rotor_limit=float(result.rotor_limit),
        saturated_fraction=float(result.saturated_fraction.max()),
        saturated_drones=sat_drones,
        warnings=tuple(warnings),
        transitions=transitions,
        min_clearance=de if ellipsoid and has_pair else None,
        clearance_pair=(ie, je) if ellipsoid and has_pair else None,
        clearance_time=float(t[ke]) if ellipsoid and has_pair else None,
        planned_min_separation=None if plan_sep is None else plan_sep[0],
        planned_separation_pair=None if plan_sep is None else plan_sep[1],
        planned_separation_time=None if plan_sep is None else plan_sep[2],
        plan_breaks=plan_sep is not None and plan_sep[3],
    )


PERCENTILES = (5.0, 50.0, 95.0)


@dataclass(frozen=True)
class RunSpread:
    """What ``runs`` flights of one design (seeds seed … seed + runs − 1) say together.

    ``error_percentiles`` (n_t, 3): at each sample the 5th, 50th and 95th percentile of the
    tracking error ‖r − p‖ over every drone of every run still flying (m; ``t`` its times, up to
    the last sample any run reached). Per run (runs,): ``min_separation`` (m, inf for one drone),
    its ``pairs``, ``max_tilt`` (deg), ``saturated_fraction`` and whether it came within the
    safety distance (``close``) or diverged."""

    runs: int
    seeds: tuple[int, ...]
    t: np.ndarray = field(repr=False)
    error_percentiles: np.ndarray = field(repr=False)
    min_separation: np.ndarray = field(repr=False)
    pairs: tuple[tuple[int, int] | None, ...] = field(repr=False)
    max_tilt: np.ndarray = field(repr=False)
    saturated_fraction: np.ndarray = field(repr=False)
    close: np.ndarray = field(repr=False)
    diverged: np.ndarray = field(repr=False)

    @property
    def close_share(self) -> float:
        """The share of runs in which some pair came within the safety distance."""
        return float(np.mean(self.close))

    @property
    def worst_run(self) -> int:
        """The run with the smallest separation."""
        return int(np.argmin(self.min_separation))

    def warnings(self, limits: Limits) -> tuple[FlightWarning, ...]:
        out = []
        n_close = int(np.sum(self.close))
        if n_close:
            pairs = [p for p, c in zip(self.pairs, self.close, strict=True) if c and p is not None]
            common = max(set(pairs), key=pairs.count)
            w = self.worst_run
            out.append(FlightWarning("runs", f"in {n_close} of {self.runs} runs two drones came within {limits.words()} "
                                             f"(most often #{common[0]} and #{common[1]}, in {pairs.count(common)}); the closest: "
                                             f"{self.min_separation[w]:.3f} m in run {w} (seed {self.seeds[w]})", common))  # fmt: skip
        n_div = int(np.sum(self.diverged))
        if n_div:
            out.append(FlightWarning("runs", f"{n_div} of {self.runs} runs diverged"))
        return tuple(out)


class RunMeasures(NamedTuple):
    """One run's part of the spread: its tracking errors (n_t, n) m, closest approach (m) and pair,
    whether two drones came within the safety distance, its largest tilt (°), saturated share, divergence."""

    error: np.ndarray
    separation: float
    pair: tuple[int, int] | None
    close: bool
    tilt: float
    saturated: float
    diverged: bool


class SpreadBuilder:
    """:class:`RunSpread` gathered run by run (``add`` of each run's ``measure``), so that a run's arrays can go once it is
    counted: memory holds one tracking error per drone and sample of every run, not every run's flight."""

    def __init__(self, n_samples: int, n: int, runs: int, seeds: tuple[int, ...], limits: Limits, sample_rate: float) -> None:
        self.errs = np.full((n_samples, runs * n), np.nan)
        self.n, self.seeds, self.limits, self.rate = n, seeds, limits, sample_rate
        self.longest = 0
        self.seps: list[float] = []
        self.pairs: list[tuple[int, int] | None] = []
        self.close: list[bool] = []
        self.tilt: list[float] = []
        self.sat: list[float] = []
        self.diverged: list[bool] = []

    def measure(self, r: FlightResult) -> RunMeasures:
        """What the spread needs of run ``r`` (any thread: it changes nothing here)."""
        flags = np.empty(self.n, dtype=np.int64)
        d, _k, a, b = separation.min_separation(r.positions, r.positions.shape[0], float(self.limits.safety_distance), flags)
        if self.limits.safety_ellipsoid is not None:  # too close by the ellipsoid; the closest pair in metres as above
            flags = self.limits.safety_check(r.positions)[4]
        return RunMeasures(r.tracking_error(), float(d), (int(a), int(b)) if a >= 0 else None, bool(np.any(flags >= 0)),
                           math.degrees(float(np.max(r.max_tilt))), float(np.max(r.saturated_fraction)), not r.success)  # fmt: skip

    def add(self, m: RunMeasures) -> None:
        """The next run's :meth:`measure`."""
        i = len(self.seps)
        self.errs[: m.error.shape[0], i * self.n : (i + 1) * self.n] = m.error
        self.longest = max(self.longest, m.error.shape[0])
        self.seps.append(m.separation)
        self.pairs.append(m.pair)
        self.close.append(m.close)
        self.tilt.append(m.tilt)
        self.sat.append(m.saturated)
        self.diverged.append(m.diverged)

    def finish(self) -> RunSpread:
        errs = self.errs[: self.longest]  # every row has a drone still flying (the longest run's)
        gaps = np.isnan(errs).any(axis=1)  # after a run diverged: its drones no longer count
        pct = np.empty((errs.shape[0], len(PERCENTILES)))
        pct[~gaps] = np.percentile(errs[~gaps], PERCENTILES, axis=1).T  # one vectorised pass (nanpercentile goes row by row)
        if gaps.any():
            pct[gaps] = np.nanpercentile(errs[gaps], PERCENTILES, axis=1).T
        return RunSpread(runs=len(self.seps), seeds=self.seeds, t=np.arange(self.longest) / self.rate, error_percentiles=pct,
                         min_separation=np.array(self.seps), pairs=tuple(self.pairs), max_tilt=np.array(self.tilt),
                         saturated_fraction=np.array(self.sat), close=np.array(self.close), diverged=np.array(self.diverged))  # fmt: skip
