"""The fastest safe design: the largest speed of a design's pole pattern that its limits allow.

All poles are scaled together (``controller.pole_scale``; for LQR the weights are scaled so that
the poles scale exactly). A speed is *safe* when the nonlinear flight does not diverge, stays
within the tilt limit and the safety distance, and saturates its rotors at most
``max_saturation`` of the time. The search scans the speeds at steps of √2 from an eighth of the
design's own, takes the fastest safe one, bisects the boundary above it to ``tolerance``, and
flies 5 % beyond the answer to report what breaks there (a safe stretch narrower than a √2 step
above the answer can be missed). Each trial is one flight of the fast simulator, and the whole search is bounded in
time (``time_limit``): an unfinished search says so and returns the best speed found.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from .controller import MAX_POLE, MIN_POLE_SCALE
from .errors import InputError
from .flight import Flight, prepare, run
from .plan import MIN_BLEND
from .scenario import Scenario
from .simulate import Model, tilt_angles

LIMITS: dict[str, str] = {
    "diverged": "the flight diverged",
    "tilt": "a drone tilted past limits.tilt_limit",
    "separation": "two drones came within limits.safety_distance (or inside limits.safety_ellipsoid)",
    "saturation": "a rotor saturated more than max_saturation of the time",
    "pole_limit": "the fastest pole reached 200 rad/s, the largest allowed",
    "plan_separation": "the planned paths themselves bring two drones within the safety distance: no controller speed or "
                       "change duration fixes it (the warning says what would)",
}
"""The registry of limits a tuned design can meet → meaning."""

BEYOND = 1.05  # the check past the answer
_clock = time.perf_counter  # the searches' clock (a test stops a search at any trial through it)
MIN_SCAN = 1.0 / 8.0  # the scan starts at this share of the design's own speed
SCAN_STEP = math.sqrt(2.0)


class _Budget:
    """A search's time limit: a trial is started only while one as long as the longest so far (its
    progress callback included) still ends within it, so that the answer comes within the limit
    (the first trial excepted: an answer needs one)."""

    def __init__(self, limit: float) -> None:
        self.limit, self.t0, self.longest = limit, _clock(), 0.0

    def elapsed(self) -> float:
        return _clock() - self.t0

    def past(self) -> bool:
        """Whether the limit has passed."""
        return self.elapsed() > self.limit

    def no_room(self) -> bool:
        """Whether a trial as long as the longest so far would end past the limit."""
        return self.elapsed() + self.longest > self.limit

    def took(self, started: float) -> None:
        """A trial started at ``started`` (a reading of the clock) has ended."""
        self.longest = max(self.longest, _clock() - started)


class _Judged:
    """A flight of a search: the value flown (the field named ``VALUE``), the limits it broke
    (``broken``, empty: safe) and what was measured against which limit (``details``)."""

    VALUE: ClassVar[str]
    broken: tuple[str, ...]
    details: tuple[str, ...]
    excess: float  # how far past its limits (:func:`excess`): 0 when safe, inf when diverged

    @property
    def safe(self) -> bool:
        return not self.broken

    def to_dict(self) -> dict[str, object]:
        return {self.VALUE: getattr(self, self.VALUE), "safe": self.safe, "broken": list(self.broken), "details": list(self.details),
                "excess": None if math.isinf(self.excess) else self.excess}  # fmt: skip


@dataclass(frozen=True)
class Trial(_Judged):
    """One flight of the search: the pole scale flown and the limits it broke (empty: safe)."""

    VALUE: ClassVar[str] = "pole_scale"
    pole_scale: float
    broken: tuple[str, ...]
    details: tuple[str, ...]  # what was measured against which limit, in words
    excess: float = 0.0


@dataclass(frozen=True)
class TuneResult:
    """The answer: the fastest safe ``pole_scale`` (None if none was found), the scenario with it,
    the limit that binds (what breaks 5 % faster, ``beyond``), every trial, and whether the
    search converged within its time."""

    pole_scale: float | None
    scenario: Scenario | None
    binding: tuple[str, ...]
    beyond: Trial | None
    trials: tuple[Trial, ...]
    converged: bool
    elapsed: float  # s
    message: str


def _check_search(max_saturation: float, tolerance: float, tolerances: tuple[float, float, str], time_limit: float) -> None:
    """A search's options: the saturation share, the bracket's ``tolerance`` in ``tolerances``
    (low, high, the check it must be finer than) and the time limit, s."""
    if not (isinstance(max_saturation, (int, float)) and 0.0 <= max_saturation <= 1.0):
        raise InputError("max_saturation", f"must be a share in [0, 1], got {max_saturation!r}")
    lo, hi, finer = tolerances
    if not (isinstance(tolerance, (int, float)) and lo <= tolerance <= hi):
        raise InputError("tolerance", f"must be in [{lo:g}, {hi:g}] (finer than the {finer}), got {tolerance!r}")
    if not (isinstance(time_limit, (int, float)) and 0.1 <= time_limit <= 60.0):
        raise InputError("time_limit", f"must be in [0.1, 60] s, got {time_limit!r}")


def judge(flight: Flight, max_saturation: float) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The limits a flight breaks, and what was measured, in words."""
    m, lim = flight.metrics, flight.scenario.limits
    broken, details = [], []
    if flight.result.status != "ok":
        broken.append("diverged")
        details.append(flight.result.message)
    if m.max_tilt > lim.tilt_limit:
        broken.append("tilt")
        details.append(f"tilt {m.max_tilt:.1f}° > {lim.tilt_limit:g}° (drone #{m.max_tilt_drone} at t = {m.max_tilt_time:.2f} s)")
    if m.min_clearance is not None and m.min_clearance < 1.0:
        a, b = m.clearance_pair or (0, 0)
        broken.append("separation")
        details.append(f"inside {lim.words()}: {m.min_clearance:.2f} of the way out (#{a} and #{b} at t = {m.clearance_time:.2f} s)")
    elif m.min_clearance is None and m.min_separation is not None and m.min_separation < lim.safety_distance:
        a, b = m.min_separation_pair or (0, 0)
        broken.append("separation")
        details.append(f"separation {m.min_separation:.3f} m < {lim.safety_distance:g} m (#{a} and #{b} at t = {m.min_separation_time:.2f} s)")
    if m.saturated_fraction > max_saturation:
        broken.append("saturation")
        details.append(f"rotors saturated {100 * m.saturated_fraction:.1f} % of the time > {100 * max_saturation:g} %")
    if m.plan_breaks:
        broken.append("plan_separation")
        details.append(next(w.message for w in m.warnings if w.code == "plan_separation"))
    return tuple(broken), tuple(details)


def excess(flight: Flight, max_saturation: float) -> float:
    """How far past its limits a flight went, as one number to rank unsafe designs by (the least
    unsafe first): the largest of the shares by which the separation fell short (1 − d/bound,
    by the ellipsoid's measure where it is set), the tilt went past its limit (tilt/limit − 1) and
    the saturated share went past max_saturation; 0 when every limit is kept, inf when it diverged."""
    m, lim = flight.metrics, flight.scenario.limits
    if flight.result.status != "ok":
        return math.inf
    out = [0.0, m.max_tilt / lim.tilt_limit - 1.0, m.saturated_fraction - max_saturation]
    if m.min_clearance is not None:
        out.append(1.0 - m.min_clearance)
    elif m.min_separation is not None and lim.safety_distance > 0:
        out.append(1.0 - m.min_separation / lim.safety_distance)
    return max(out)


def least_unsafe_words(trials: Sequence[_Judged], unit: str = "") -> str:
    """"the least unsafe: pole_scale 0.5 (separation 0.45 m < 0.5 m …), 10 % past its limits" of
    unsafe trials; empty when none was flown or each diverged."""
    flown = [t for t in trials if not math.isinf(t.excess)]
    if not flown:
        return ""
    t = min(flown, key=lambda q: q.excess)
    what = "; ".join(d for d, b in zip(t.details, t.broken, strict=True) if b != "plan_separation")
    return f"the least unsafe: {t.VALUE} {getattr(t, t.VALUE):.4g}{unit} ({what}), {100 * t.excess:.0f} % past its limits"


def fastest_safe(
    scenario: Scenario,
    *,
    max_saturation: float = 0.05,
    tolerance: float = 0.01,
    time_limit: float = 5.0,
    progress: Callable[[Trial], None] | None = None,
) -> TuneResult:
    """Search the largest safe ``controller.pole_scale`` of ``scenario`` on the nonlinear model.

    Parameters
    ----------
    max_saturation : largest allowed share of samples with a rotor command outside [0, ω_max], in [0, 1].
    tolerance : relative width of the final bracket (0.01: within 1 %).
    time_limit : s, wall time of the whole search: a trial starts only while one as long as the
        longest so far still ends within it (the first always); then the best safe speed found is returned.
    progress : called with every trial as it is flown.
    """
    _check_search(max_saturation, tolerance, (1e-4, 0.04, "5 % check beyond"), time_limit)
    budget = _Budget(time_limit)
    base = scenario.with_(model=Model.NONLINEAR)
    own = base.controller.pole_scale
    unit = base.controller.designed().fastest_rate / own  # the fastest pole at pole_scale 1
    top = MAX_POLE / unit  # the largest scale the declarations allow
    cache: dict[float, Trial] = {}  # pole scale → its trial, in the order flown
    prepared = prepare(base)  # terms, plan, start states and air, once for every trial

    def fly(scale: float) -> Trial:
        scale = min(scale, top)
        if scale in cache:
            return cache[scale]
        started = _clock()
        trial_sc = base.with_(controller=replace(base.controller, pole_scale=scale))
        flight = run(trial_sc, prepared=prepared.with_design(trial_sc.controller.designed()))
        broken, details = judge(flight, max_saturation)
        trial = Trial(scale, broken, details, excess(flight, max_saturation))
        cache[scale] = trial
        if progress is not None:
            progress(trial)
        budget.took(started)
        return trial

    def next_unsafe(scale: float) -> float | None:
        """The first unsafe scan speed above ``scale``; the largest allowed one if none (it may be
        safe: the bisection then confirms it), None at the top."""
        higher = [t.pole_scale for t in scan if t.pole_scale > scale and not t.safe]
        return higher[0] if higher else (None if scale >= top else top)

    # scan upward at steps of √2 from an eighth of the design's speed: the safe speeds need not be
    # one interval (too slow a controller lags into its neighbours, too fast a one tilts and
    # saturates), so the answer is the top of the fastest safe stretch the scan finds. Above two
    # diverged trials in a row every faster design diverges too (and such flights end early).
    scan: list[Trial] = []
    s = max(own * MIN_SCAN, MIN_POLE_SCALE)  # (no slower than the slowest pole_scale allowed)
    diverged_in_a_row = 0
    while s <= top * (1 + 1e-12) and diverged_in_a_row < 2 and not (scan and budget.no_room()):  # (one trial at least: an answer)
        t = fly(s)
        scan.append(t)
        if "plan_separation" in t.broken:  # the plan is the same at every speed: no speed is safe
            return TuneResult(None, None, t.broken, t, tuple(cache.values()), True, budget.elapsed(),
                              f"no safe speed: {t.details[t.broken.index('plan_separation')]}")  # fmt: skip
        diverged_in_a_row = diverged_in_a_row + 1 if "diverged" in t.broken else 0
        s *= SCAN_STEP
    safe = [t for t in scan if t.safe]
    if not safe:
        slowest = scan[0]
        least = least_unsafe_words(scan)
        return TuneResult(None, None, slowest.broken, slowest, tuple(cache.values()), not budget.past(), budget.elapsed(),
                          f"no safe speed from pole_scale {slowest.pole_scale:.4g} up; at the slowest: {'; '.join(slowest.details)}"
                          + (f"; {least}" if least else ""))  # fmt: skip
    lo = safe[-1].pole_scale
    hi = next_unsafe(lo)
    converged = True
    beyond: Trial | None = None
    while True:
        while hi is not None and hi / lo > 1.0 + tolerance and not budget.no_room():
            mid = lo * math.sqrt(hi / lo)  # the geometric mean, without underflow at tiny scales
            if fly(mid).safe:
                lo = mid
            else:
                hi = mid
        if hi is None:  # safe up to the largest allowed poles
            break
        if hi / lo > 1.0 + tolerance:
            converged = False
            beyond = cache.get(min(hi, top))  # None: the scan stopped before it flew the top of the bracket
            break
        if budget.no_room():  # the 5 % check is a trial more, not flown past the limit: what broke at the bracket's top says it
            converged = False
            beyond = cache.get(min(hi, top))
            break
        beyond = fly(lo * BEYOND)
        if not beyond.safe or budget.no_room():
            break
        lo = beyond.pole_scale  # a safe stretch beyond the boundary: its top is further up
        hi = next_unsafe(lo)
    best = base.with_(controller=replace(base.controller, pole_scale=lo), model=scenario.model)
    elapsed = budget.elapsed()
    if beyond is None or beyond.safe:
        binding: tuple[str, ...] = ("pole_limit",) if lo >= top else ()
        msg = (f"safe up to the largest allowed poles: pole_scale {lo:.4g}" if lo >= top else
               f"safe at pole_scale {lo:.4g}; the search ran out of time before finding a limit")  # fmt: skip
        converged = converged and lo >= top
    else:
        binding = beyond.broken
        msg = (f"fastest safe pole_scale {lo:.4g} (×{lo / own:.3g} the design's); at ×{beyond.pole_scale / lo:.3g} "
               f"faster: {'; '.join(beyond.details)}")  # fmt: skip
        if not converged and hi is not None:
            msg += f" (the search stopped after {time_limit:g} s with the limit bracketed within {100 * (hi / lo - 1):.0f} %)"
    return TuneResult(lo, best, binding, beyond, tuple(cache.values()), converged, elapsed, msg)


# --- the shortest safe formation change ---------------------------------------------------------

SHORTER = 0.9  # the check below the answer: what binds 10 % shorter
MIN_CHANGE = MIN_BLEND  # s, the shortest change the scan tries (the shortest a blend may be)


@dataclass(frozen=True)
class ChangeTrial(_Judged):
    """One flight of the change search: the change's duration (s) and the limits broken (empty: safe)."""

    VALUE: ClassVar[str] = "duration"
    duration: float
    broken: tuple[str, ...]
    details: tuple[str, ...]
    excess: float = 0.0


@dataclass(frozen=True)
class ChangeSearch:
    """The shortest safe duration of one formation change (None if none up to the longest the
    plan allows), the scenario with it, what binds 10 % shorter (``shorter``), every trial, and
    the window judged: from the change's start to the next event's (or the flight's end)."""

    index: int
    duration: float | None
    scenario: Scenario | None
    binding: tuple[str, ...]
    shorter: ChangeTrial | None
    trials: tuple[ChangeTrial, ...]
    window: tuple[float, float]
    longest: float
    converged: bool
    elapsed: float
    message: str


AFTER_CHANGE = 1.0  # s: the rotors' saturation is counted over the change and this long after it


def judge_window(flight: Flight, start: float, end: float, max_saturation: float,
                 saturation_end: float | None = None) -> tuple[tuple[str, ...], tuple[str, ...], float]:  # fmt: skip
    """The limits a flight breaks between ``start`` and ``end`` (s): divergence, separation, tilt,
    rotor saturation as a share of the samples from ``start`` to ``saturation_end`` (else
    ``end``), and planned paths that meet there; in words too; and how far past them
    (:func:`excess`, over the window)."""
    r, lim = flight.result, flight.scenario.limits
    broken, details, past = [], [], [0.0]
    k0, k1 = r.window(start, end)
    if r.status != "ok" and r.diverged_at is not None and r.diverged_at <= end + 1e-9:
        broken.append("diverged")
        details.append(r.message)
        past.append(math.inf)
    if k1 <= k0:
        return tuple(broken), tuple(details), max(past)
    n = r.n_drones
    if n > 1:
        d, k, i, j, _close = lim.safety_check(r.positions[k0:k1])
        if d < lim.bound:
            broken.append("separation")
            what = f"separation {d:.3f} m < {lim.safety_distance:g} m"
            if lim.safety_ellipsoid is not None:
                what = f"inside {lim.words()} ({d:.2f} of the way out)"
            details.append(f"{what} (#{i} and #{j} at t = {(k0 + k) / r.sample_rate:.2f} s)")
        if lim.bound > 0:
            past.append(1.0 - d / lim.bound)
    tilt = np.degrees(tilt_angles(r.attitudes[k0:k1]))
    kt, jt = np.unravel_index(int(np.argmax(tilt)), tilt.shape)
    past.append(tilt[kt, jt] / lim.tilt_limit - 1.0)
    if tilt[kt, jt] > lim.tilt_limit:
        broken.append("tilt")
        details.append(f"tilt {tilt[kt, jt]:.1f}° > {lim.tilt_limit:g}° (drone #{jt} at t = {(k0 + kt) / r.sample_rate:.2f} s)")
    saturated = r.saturated()
    if saturated is not None:
        ks = k1 if saturation_end is None else min(k1, max(k0 + 1, r.window(start, saturation_end)[1]))
        sat = saturated[k0:ks].mean(axis=0).max()
        past.append(sat - max_saturation)
        if sat > max_saturation:
            broken.append("saturation")
            details.append(f"rotors saturated {100 * sat:.1f} % of the time from {start:g} to {ks / r.sample_rate:.3g} s "
                           f"> {100 * max_saturation:g} %")  # fmt: skip
    m = flight.metrics
    if m.plan_breaks and m.planned_separation_time is not None and start <= m.planned_separation_time <= end:
        broken.append("plan_separation")
        details.append(next(w.message for w in m.warnings if w.code == "plan_separation"))
    return tuple(broken), tuple(details), float(max(past))


def shortest_safe_change(
    scenario: Scenario,
    index: int = 0,
    *,
    max_saturation: float = 0.05,
    tolerance: float = 0.02,
    time_limit: float = 10.0,
    progress: Callable[[ChangeTrial], None] | None = None,
) -> ChangeSearch:
    """The shortest duration of ``formation_changes[index]`` whose flight (nonlinear model) stays
    safe from the change's start until the next event starts (or the flight ends): no
    divergence, no two drones within the safety distance, no tilt past the limit, and rotors
    saturated at most ``max_saturation`` of the time during the change and the second after it.

    The scan doubles the duration every two trials (steps of √2) from 0.1 s up to the longest
    the plan leaves, then bisects the last unsafe and the first safe duration to ``tolerance``,
    and flies 10 % shorter than the answer to report what binds there. Bounded by ``time_limit`` s.
    """
    changes = scenario.formation_changes
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(changes):
        raise InputError("index", f"must name a formation change, in [0, {len(changes) - 1}], got {index!r}" if changes
                         else "the design has no formation_changes to search")  # fmt: skip
    _check_search(max_saturation, tolerance, (1e-3, 0.05, "10 % check"), time_limit)
    budget = _Budget(time_limit)
    base = scenario.with_(model=Model.NONLINEAR)
    change = changes[index]
    nxt = [c.at for c in changes[index + 1 :]] + ([base.landing.at] if base.landing is not None else [])
    window_end = nxt[0] if nxt else base.duration
    longest = window_end - change.at
    cache: dict[float, ChangeTrial] = {}

    def with_duration(d: float) -> Scenario:
        new = tuple(replace(c, duration=d) if i == index else c for i, c in enumerate(changes))
        return base.with_(formation_changes=new)

    def fly(d: float) -> ChangeTrial:
        d = min(d, longest)
        if d in cache:
            return cache[d]
        started = _clock()
        flight = run(with_duration(d), record_rotors=True)
        broken, details, past = judge_window(flight, change.at, window_end, max_saturation, change.at + d + AFTER_CHANGE)
        trial = ChangeTrial(d, broken, details, past)
        cache[d] = trial
        if progress is not None:
            progress(trial)
        budget.took(started)
        return trial

    d = min(MIN_CHANGE, longest)
    last_unsafe: float | None = None
    first_safe: ChangeTrial | None = None
    while not budget.no_room():
        t = fly(d)
        if t.safe:
            first_safe = t
            break
        last_unsafe = d
        if d >= longest:
            break
        d = min(d * SCAN_STEP, longest)
    window = (change.at, window_end)
    if first_safe is None:
        worst = cache[max(cache)] if cache else None
        why = "; ".join(worst.details) if worst else "no trial flown"
        least = least_unsafe_words(list(cache.values()), " s")
        return ChangeSearch(index, None, None, worst.broken if worst else (), worst, tuple(cache.values()), window, longest,
                            not budget.past(), budget.elapsed(),
                            f"no safe duration up to {longest:.3g} s (the longest before the next event); at the longest: {why}"
                            + (f"; {least}" if least else ""))  # fmt: skip
    hi = first_safe.duration
    lo = last_unsafe
    while lo is not None and hi / lo > 1.0 + tolerance and not budget.no_room():
        mid = math.sqrt(hi * lo)
        if fly(mid).safe:
            hi = mid
        else:
            lo = mid
    converged = lo is None or hi / lo <= 1.0 + tolerance
    checked = hi * SHORTER >= MIN_CHANGE
    shorter = fly(hi * SHORTER) if checked and not budget.no_room() else None  # (a trial more: not flown past the limit)
    best = with_duration(hi).with_(model=scenario.model)
    if shorter is not None and not shorter.safe:
        binding = shorter.broken
        msg = (f"shortest safe duration of formation change {index + 1}: {hi:.3g} s; 10 % shorter ({shorter.duration:.3g} s): "
               + "; ".join(shorter.details))  # fmt: skip
    else:
        binding = ()
        msg = f"formation change {index + 1} is safe at {hi:.3g} s" + (" (the shortest a change may be)" if lo is None else "")
        if shorter is not None and lo is not None:
            msg += "; 10 % shorter is safe too: the safe durations are not one interval"
    if not converged:
        msg += f" (the search stopped after {time_limit:g} s, bracketed within {100 * (hi / lo - 1):.0f} %)" if lo else ""
    if checked and shorter is None:
        msg += f" (the check 10 % shorter did not fit in the {time_limit:g} s)"
    return ChangeSearch(index, hi, best, binding, shorter, tuple(cache.values()), window, longest, converged,
                        budget.elapsed(), msg)  # fmt: skip


__all__ = ["LIMITS", "Trial", "TuneResult", "fastest_safe", "judge", "ChangeTrial", "ChangeSearch", "shortest_safe_change", "judge_window", "excess"]
