"""The planned path of a flight: formation changes in flight, take-off and landing.

A flight without them flies one formation from t = 0 (the thesis's). A *plan* is a sequence of
phases, each a full set of reference terms (``tracks.TrackTerms``) with its lags: the first
formation, each ``formation_changes`` entry's formation, and, around them, the drones' ground
positions held still (before a take-off, after a landing). Between two phases the reference
blends over the change's duration T as (1 − s) r_a + s r_b with s the C⁴ smooth step of
``engine.reference.SMOOTH_STEP``, so every derivative up to the 4th, which the controller feeds
forward, is continuous. Drone j flies phase p from row p·n + j of the stacked terms; the
compiled loops evaluate the blend (``engine.reference.reference``; :func:`planned_references` here).

Which drone takes which slot of the next formation is the change's ``assignment``: ``keep``
(drone j takes slot j) or ``optimal`` (the assignment that minimises the sum of squared
distances between each drone's place in the old formation and its slot in the new one, both at
the start of the change: ``scipy.optimize.linear_sum_assignment``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .engine.reference import STEP_TABLE
from .errors import InputError
from .fields import CHOICE, NESTED, build, declare, dump, json_schema, validate
from .formations import Formation
from .tracks import TrackTerms, evaluate, positions

MAX_CHANGES = 32
ASSIGNMENTS: dict[str, str] = {
    "optimal": "the drones take the new formation's slots so that the sum of squared distances between each drone's "
               "place in the old formation and its new slot, both at the start of the change, is smallest",
    "keep": "drone j takes slot j of the new formation",
}  # fmt: skip
MIN_BLEND = 0.1  # s: a shorter blend would ask the fixed-step integrator for steps under 1.6 ms (simulate.integrator_step)
BLEND_DURATION: dict[str, Any] = dict(unit="s", min=MIN_BLEND, max=600.0, ui=(0.2, 20.0, 0.1))


@dataclass(frozen=True)
class FormationChange:
    """A change to another formation in flight: from ``at`` for ``duration`` s."""

    at: float = declare(10.0, unit="s", doc="when the change starts", min=0.0, max=600.0, label="Change at", ui=(0.0, 120.0, 0.1))
    duration: float = declare(4.0, doc="how long the blend from the old formation to the new one lasts", label="Change duration",
                              **BLEND_DURATION)  # fmt: skip
    formation: Formation = declare(kind=NESTED, nested=Formation, factory=Formation, doc="the formation changed to (N stays the same)")
    assignment: str = declare("optimal", kind=CHOICE, choices=tuple(ASSIGNMENTS), label="Assignment",
                              doc="; ".join(f"{k}: {v}" for k, v in ASSIGNMENTS.items()))  # fmt: skip

    def __post_init__(self) -> None:
        validate(self, "formation_change.")

    def to_dict(self) -> dict[str, Any]:
        return dump(self)


@dataclass(frozen=True)
class Landing:
    """Every drone comes down to its ground position from ``at`` for ``duration`` s."""

    at: float = declare(25.0, unit="s", doc="when the descent starts", min=0.0, max=600.0, label="Landing at", ui=(0.0, 120.0, 0.1))
    duration: float = declare(4.0, doc="how long the descent lasts", label="Landing duration", **BLEND_DURATION)

    def __post_init__(self) -> None:
        validate(self, "landing.")

    def to_dict(self) -> dict[str, Any]:
        return dump(self)


@dataclass(frozen=True)
class Takeoff:
    """Every drone's reference starts at its ground position and climbs into the first formation."""

    duration: float = declare(4.0, doc="how long the climb from the ground to the first formation lasts", label="Take-off duration",
                              **BLEND_DURATION)  # fmt: skip

    def __post_init__(self) -> None:
        validate(self, "takeoff.")

    def to_dict(self) -> dict[str, Any]:
        return dump(self)


def parse_changes(value: Any, where: str) -> tuple[FormationChange, ...]:
    if isinstance(value, tuple) and all(isinstance(v, FormationChange) for v in value):
        return value
    if not isinstance(value, list):
        raise InputError(where, "must be a list of {at, duration, formation, assignment} objects")
    if len(value) > MAX_CHANGES:
        raise InputError(where, f"at most {MAX_CHANGES} changes, got {len(value)}")
    return tuple(v if isinstance(v, FormationChange) else build(FormationChange, v, f"{where}[{i}]") for i, v in enumerate(value))


def changes_schema() -> dict[str, Any]:
    return {"type": "array", "items": json_schema(FormationChange), "maxItems": MAX_CHANGES}


@dataclass(frozen=True)
class Window:
    """One blend of a plan: what it is (``takeoff``, ``change`` with its index, ``landing``),
    its start and end (s)."""

    kind: str
    index: int
    start: float
    end: float

    @property
    def name(self) -> str:
        return f"formation change {self.index + 1}" if self.kind == "change" else self.kind.replace("takeoff", "take-off")


@dataclass(frozen=True)
class Plan:
    """The stacked phases of a planned flight (see the module's text).

    ``terms`` and ``lag`` hold P phases, drone j of phase p in row p·n + j; ``schedule``
    (P − 1, 2) each blend's start and duration (s); ``windows`` say what each blend is;
    ``slots`` (P, n) which slot of its phase's formation each drone flies; ``ground`` (n, 3) m
    the drones' ground positions."""

    n: int
    terms: TrackTerms
    lag: np.ndarray
    schedule: np.ndarray
    windows: tuple[Window, ...]
    slots: np.ndarray
    ground: np.ndarray

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """Every drone's planned reference at times ``t`` (s): (n_t, n, 4, 5), channels (x, y, z, ψ),
        derivative orders 0..4."""
        return planned_references(self.terms, self.lag, self.schedule, t)


def smooth_step(u: np.ndarray, T: float) -> np.ndarray:
    """(5, …): the blend s(u) and its first four time derivatives at u = (t − t₀)/T of a blend
    lasting T s (``engine.reference.smooth_step``, over arrays)."""
    out = np.zeros((5, *np.shape(u)))
    for d, row in enumerate(STEP_TABLE):
        for c in row[::-1]:
            out[d] = out[d] * u + c
        out[d] /= T**d
    return out


def _by_phase(terms: TrackTerms, lag: np.ndarray, schedule: np.ndarray, t: np.ndarray,
              of: Callable[[TrackTerms, np.ndarray, np.ndarray], np.ndarray], tail: tuple[int, ...],
              mix: Callable[[np.ndarray, np.ndarray, np.ndarray, float], np.ndarray]) -> np.ndarray:  # fmt: skip
    """Stacked phases (rows p·n + j of ``terms`` and ``lag``) evaluated at times ``t`` (s) by ``of``
    (n_t, n, *tail): each time's phase, and inside a blend ``mix(r_a, r_b, u, T)`` of the phase
    before and the phase after at u = (t − t₀)/T of a blend lasting T s."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    schedule = np.asarray(schedule, dtype=float).reshape(-1, 2)
    n = terms.poly.shape[0] // (schedule.shape[0] + 1)
    if schedule.shape[0] == 0:
        return of(terms, t, lag)

    def phase(p: int, ts: np.ndarray) -> np.ndarray:
        rows = slice(p * n, (p + 1) * n)
        return of(TrackTerms(terms.poly[rows], terms.cos_amp[rows], terms.sin_amp[rows], terms.freqs), ts, lag[rows])

    out = np.empty((t.shape[0], n, *tail))
    ph = np.searchsorted(schedule[:, 0], t, side="right")  # the phase flown at each time
    for p in np.unique(ph).tolist():
        sel = np.flatnonzero(ph == p)
        ts = t[sel]
        out[sel] = phase(p, ts)
        if p > 0:
            start, dur = schedule[p - 1]
            blend = ts < start + dur
            if blend.any():
                at = sel[blend]
                out[at] = mix(phase(p - 1, ts[blend]), out[at], (ts[blend] - start) / dur, dur)
    return out


BINOMIAL = ((1,), (1, 1), (1, 2, 1), (1, 3, 3, 1), (1, 4, 6, 4, 1))


def _mix_references(ra: np.ndarray, rb: np.ndarray, u: np.ndarray, dur: float) -> np.ndarray:
    """(1 − s) r_a + s r_b with every derivative by Leibniz's rule (see :func:`planned_references`)."""
    dq = rb - ra
    s = smooth_step(u, dur)  # (5, m)
    mixed = ra.copy()
    for d in range(5):
        for k in range(d + 1):
            mixed[..., d] += BINOMIAL[d][k] * s[k][:, None, None] * dq[..., d - k]
    return mixed


def planned_references(terms: TrackTerms, lag: np.ndarray, schedule: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Every drone's reference at times ``t`` (s) of stacked phases (rows p·n + j of ``terms`` and
    ``lag``) and the blends ``schedule`` (P − 1, 2): (n_t, n, 4, 5), as the loops fly it — the
    phase's terms, or inside a blend (1 − s) r_a + s r_b with every derivative by Leibniz's rule,
    r⁽ᵈ⁾ = r_a⁽ᵈ⁾ + Σₖ C(d, k) s⁽ᵏ⁾ (r_b − r_a)⁽ᵈ⁻ᵏ⁾."""
    return _by_phase(terms, lag, schedule, t, evaluate, (4, 5), _mix_references)


def planned_positions(terms: TrackTerms, lag: np.ndarray, schedule: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Every drone's planned position at times ``t`` (s), (n_t, n, 3) m: :func:`planned_references`'s
    ``[..., :3, 0]`` to rounding, without the derivatives and yaw (``tracks.positions`` per phase,
    (1 − s) r_a + s r_b inside a blend)."""
    return _by_phase(terms, lag, schedule, t, positions, (3,),
                     lambda ra, rb, u, dur: ra + smooth_step(u, dur)[0][:, None, None] * (rb - ra))  # fmt: skip


def stack(phases: list[tuple[TrackTerms, np.ndarray]]) -> tuple[TrackTerms, np.ndarray]:
    """One set of terms holding every phase (rows p·n + j) on the union of their frequencies."""
    freqs: list[float] = []
    for terms, _ in phases:
        for w in terms.freqs.tolist():
            if w not in freqs:
                freqs.append(w)
    n = phases[0][0].poly.shape[0]
    out = TrackTerms.zeros(n * len(phases), freqs)
    lag = np.zeros(n * len(phases))
    for p, (terms, plag) in enumerate(phases):
        rows = slice(p * n, (p + 1) * n)
        out.poly[rows] = terms.poly
        for k, w in enumerate(terms.freqs.tolist()):
            col = freqs.index(w)
            out.cos_amp[rows, :, col] += terms.cos_amp[:, :, k]
            out.sin_amp[rows, :, col] += terms.sin_amp[:, :, k]
        lag[rows] = plag
    return out, lag


def held(positions: np.ndarray) -> TrackTerms:
    """Terms of references standing still at ``positions`` (n, 3), m."""
    terms = TrackTerms.zeros(positions.shape[0], [])
    terms.poly[:, :3, 0] = positions
    return terms


def take(terms: TrackTerms, lag: np.ndarray, order: np.ndarray) -> tuple[TrackTerms, np.ndarray]:
    """The rows ``order`` of a phase: drone j flies slot order[j]."""
    return TrackTerms(terms.poly[order], terms.cos_amp[order], terms.sin_amp[order], terms.freqs), lag[order]


def assign(current: np.ndarray, slots: np.ndarray, how: str) -> np.ndarray:
    """Which slot each drone takes: ``current`` (n, 3) the drones' places, ``slots`` (n, 3) the
    new formation's, both at the start of the change."""
    n = current.shape[0]
    if how == "keep":
        return np.arange(n)
    from scipy.optimize import linear_sum_assignment  # (here: importing scipy.optimize costs every start 0.1 s)

    cost = ((current[:, None, :] - slots[None, :, :]) ** 2).sum(axis=2)
    rows, cols = linear_sum_assignment(cost)
    order = np.empty(n, dtype=np.int64)
    order[rows] = cols
    return order


def build_plan(formation_terms: list[tuple[TrackTerms, np.ndarray]], changes: tuple[FormationChange, ...],
               ground: np.ndarray, takeoff: Takeoff | None, landing: Landing | None) -> Plan:  # fmt: skip
    """The plan of a flight: ``formation_terms`` the first formation's and each change's
    (terms, lag) with drone j in slot j; ``ground`` (n, 3) the ground positions."""
    n = ground.shape[0]
    phases: list[tuple[TrackTerms, np.ndarray]] = []
    schedule: list[tuple[float, float]] = []
    windows: list[Window] = []
    slots: list[np.ndarray] = []
    if takeoff is not None:
        phases.append((held(ground), np.zeros(n)))
        slots.append(np.arange(n))
        schedule.append((0.0, takeoff.duration))
        windows.append(Window("takeoff", 0, 0.0, takeoff.duration))
    phases.append(formation_terms[0])
    slots.append(np.arange(n))
    for i, change in enumerate(changes):
        terms, lag = formation_terms[i + 1]
        now = evaluate(phases[-1][0], np.array([change.at]), phases[-1][1])[0, :, :3, 0]
        new = evaluate(terms, np.array([change.at]), lag)[0, :, :3, 0]
        order = assign(now, new, change.assignment)
        phases.append(take(terms, lag, order))
        slots.append(order)
        schedule.append((change.at, change.duration))
        windows.append(Window("change", i, change.at, change.at + change.duration))
    if landing is not None:
        phases.append((held(ground), np.zeros(n)))
        slots.append(np.arange(n))
        schedule.append((landing.at, landing.duration))
        windows.append(Window("landing", 0, landing.at, landing.at + landing.duration))
    terms, lag = stack(phases)
    return Plan(n=n, terms=terms, lag=lag, schedule=np.array(schedule, dtype=float).reshape(-1, 2),
                windows=tuple(windows), slots=np.array(slots), ground=ground)  # fmt: skip
