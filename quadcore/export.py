"""Export a design's planned paths in the files real fleets fly (Crazyflie, Skybrush) and show tools read (VVIZ).

What is exported is each drone's *planned path*, the reference (with its take-off, formation
changes and landing), not the simulated flight: the simulation is the path's safety check, and
its warnings go into the export's summary. The planned path is exact (harmonics, blended by a
C⁴ smooth step), so each format's curves are fitted to it and the largest distance between
them, over a dense sampling, is reported as ``max_deviation``.

- ``crazyflie``: per drone the piecewise polynomial of Crazyswarm2's ``uav_trajectory`` (CSV
  ``Duration,x^0,…,x^7,y^0,…,yaw^7``, ascending powers, time from 0 in each piece). Each piece
  is the degree-7 Hermite interpolant of the planned path's value and first three derivatives
  at its two ends, so consecutive pieces agree to the 3rd derivative; 2 to 31 pieces (the
  Crazyflie's 4 KB trajectory memory, 132 bytes a piece; Crazyswarm2's loader cannot read one).
  ``encoding`` "compressed" writes the same pieces in the firmware's compressed format instead
  (``quadcore.crazyflie``: up to 90 pieces of whole milliseconds), per drone its bytes
  (``cfN.bin``) and cflib's arguments (``cfN.json``). ``crazyflies.yaml``: Crazyswarm2's own
  template's form, each drone its radio URI and its start on the ground.
- ``skyc``: a Skybrush show (``show.json``, ``version: 1``): per drone its home and trajectory
  ``points`` ``[t, [x, y, z], [control points]]``, each segment the same degree-7 piece as a
  Bézier curve (6 inner control points) on whole milliseconds, and ``settings.validation``
  from the limits; the segments lengthen where a Crazyflie's memory would not hold the show as
  Skybrush uploads it (compressed).
- ``skybrush-csv``: per drone ``Time_msec,x,y,z,Red,Green,Blue`` sampled at ``csv_rate``
  (linear interpolation between rows is what the deviation measures); the zip holds only the
  drones' files (Skybrush Studio reads every member as one), the summary goes beside it.
- ``vviz``: the VVIZ 1.0 drone show interchange file (``show.vviz``, JSON) that Finale 3D imports
  to script pyrotechnics beside the drones: per drone its home and position deltas at
  ``csv_rate`` (:func:`vviz`), for visualising the show, not flying it.

A show begins and ends on the ground: a design without take-off or landing gets them
(``ground`` "add", the times in the summary's ``ground``) or is refused ("refuse"). A design
whose flight is not safe (``UNSAFE`` warnings) raises ``UnsafeExport`` unless ``allow_unsafe``.

``room`` (``[x, y, z]`` m) fits the design into a box centred on the origin with its floor at
z = 0: positions scale by one factor s ≤ 1 about the design's horizontal centre and the ground
(or its lowest point, if it goes below the ground),
and time stretches by τ ≥ 1 so that speeds (and accelerations) stay within ``max_speed``
(``max_acceleration``); the d-th derivative scales by s / τᵈ.
"""

from __future__ import annotations

import colorsys
import io
import json
import math
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from . import crazyflie
from .engine import separation
from .errors import InputError, UnsafeExport
from .fields import BOOLEAN, CHOICE, CUSTOM, INTEGER, Spec, build, declare, dump, validate
from .flight import Flight, run
from .metrics import SAFETY_CODES
from .plan import Landing, Takeoff
from .scenario import Scenario, formation_terms, ground_positions, plan
from .tracks import evaluate

FORMATS: dict[str, str] = {
    "crazyflie": "Crazyswarm2: one uav_trajectory CSV of degree-7 polynomial pieces per drone, and crazyflies.yaml",
    "skyc": "Skybrush: a show file (show.json) with each drone's Bézier trajectory and the show's validation limits",
    "skybrush-csv": "Skybrush: one CSV per drone, Time_msec,x,y,z,Red,Green,Blue",
    "vviz": "Finale 3D and other show tools (pyrotechnics beside the drones): show.vviz, the VVIZ 1.0 JSON interchange file, "
            "each drone's home and its position deltas at csv_rate in the ogl frame (X east, Y up, Z south)",
}
"""The registry of export formats → what they hold."""
SAMPLED = ("skybrush-csv", "vviz")  # formats of positions sampled at csv_rate (the others: polynomial pieces)

MAX_PIECES = crazyflie.COMPRESSED_MAX  # the most pieces a Crazyflie's 4 KB trajectory memory holds (compressed; poly4d: 31)
DEGREE = 7
FIT_RATE = 200  # Hz: the path's extent and peak speed for a room fit are read at this rate (the box holds to ~0.1 mm)
CHECK_PER_PIECE = 64  # samples per piece at which the deviation is measured
MAX_POINTS = 1_000_000  # drone-samples of the planned path one check evaluates (160 MB at most; fewer samples for big fleets)
MAX_ROWS = 500_000  # rows of a skybrush-csv export, all drones together (≈ 20 MB of text, a few seconds)
MAX_SEGMENTS = 50_000  # Bézier segments of a skyc export, all drones together (≈ 25 MB of JSON, a few seconds)


def _grid(duration: float, rate: float, n: int) -> np.ndarray:
    """Times on [0, duration] at ``rate`` Hz, or fewer so that n drones × samples ≤ MAX_POINTS."""
    k = int(min(duration * rate, MAX_POINTS / max(n, 1)))
    return np.linspace(0.0, duration, max(2, k + 1))
ROOM_SIDE = Spec(kind="number", doc="room size", unit="m", min=0.1, max=10000.0)


def _parse_room(value: Any, where: str) -> tuple[float, float, float] | None:
    if value is None:
        return None
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise InputError(where, f"must be [x, y, z], the room's size in m, each in {ROOM_SIDE.range_text()}, got {value!r:.60}")
    x, y, z = (ROOM_SIDE.check(v, f"{where}[{i}]") for i, v in enumerate(value))
    return (x, y, z)


ROOM = (_parse_room, lambda v: None if v is None else list(v),
        {"anyOf": [{"type": "array", "items": ROOM_SIDE.schema(), "minItems": 3, "maxItems": 3}, {"type": "null"}]})  # fmt: skip


GROUND = {"add": "a design without take-off or landing gets them (a climb from the ground positions, a descent after the "
                 "flight's end at most 0.5 m/s, at least 6 s; the summary states their times)",
          "refuse": "a design without take-off or landing is refused, naming the one missing"}
ENCODINGS = {"poly4d": "Crazyswarm2's uav_trajectory CSV (poly4d: 132 bytes a piece, 31 pieces in the 4,096-byte memory)",
             "compressed": "the firmware's compressed format (Bézier pieces in mm and ms, what Skybrush uploads: up to 90 pieces), "
                           "per drone its bytes (cfN.bin) and cflib's CompressedStart/CompressedSegment arguments (cfN.json)"}


@dataclass(frozen=True)
class ExportOptions:
    """How to export: the format, the pieces, an optional room to fit the design into, and what
    to do about a design that does not start and end on the ground or is not safe."""

    format: str = declare("crazyflie", kind=CHOICE, choices=tuple(FORMATS), doc="; ".join(f"{k}: {v}" for k, v in FORMATS.items()))
    pieces: int | None = declare(None, kind=INTEGER, nullable=True, min=2, max=crazyflie.COMPRESSED_MAX,
                                 doc="polynomial pieces per drone (crazyflie; none: the most the Crazyflie's memory holds, "
                                     f"{crazyflie.POLY4D_MAX} poly4d or {crazyflie.COMPRESSED_MAX} compressed; at most "
                                     f"{crazyflie.POLY4D_MAX} poly4d; 2 at least: Crazyswarm2 cannot load one)")  # fmt: skip
    encoding: str = declare("poly4d", kind=CHOICE, choices=tuple(ENCODINGS), doc="crazyflie: " + "; ".join(f"{k}: {v}" for k, v in ENCODINGS.items()))
    drones_per_radio: int = declare(15, kind=INTEGER, min=1, max=100, doc="crazyflie: drones sharing one Crazyradio "
                                    "(each dongle on its own channel, each drone its own address)")  # fmt: skip
    segment: float = declare(1.0, unit="s", doc="longest Bézier segment (skyc; longer where each Crazyflie's 4,096 bytes "
                             "would not hold the show, stated)", min=0.05, max=60.0)  # fmt: skip
    csv_rate: float = declare(25.0, unit="Hz", doc="rows per second (skybrush-csv), positions per second (vviz)", min=1.0, max=1000.0)
    room: tuple[float, float, float] | None = declare(None, kind=CUSTOM, nullable=True, unit="m", custom=ROOM,
                                                      doc="fit into a room: [x, y, z] size of a box centred on the origin, "
                                                          "floor at z = 0 (none: the design's own size)")  # fmt: skip
    max_speed: float | None = declare(None, unit="m/s", nullable=True, min=0.01, max=100.0,
                                      doc="the fitted design's largest speed (time stretches to keep it)")  # fmt: skip
    max_acceleration: float | None = declare(None, unit="m/s²", nullable=True, min=0.01, max=100.0,
                                             doc="the fitted design's largest acceleration (time stretches to keep it)")  # fmt: skip
    ground: str = declare("add", kind=CHOICE, choices=tuple(GROUND), doc="; ".join(f"{k}: {v}" for k, v in GROUND.items()))
    allow_unsafe: bool = declare(False, kind=BOOLEAN, doc="export a design whose flight diverges, comes too close or breaks a "
                                 "limit (refused otherwise; the summary then says it is unsafe)")  # fmt: skip

    def __post_init__(self) -> None:
        validate(self, "")
        if self.format == "crazyflie" and self.encoding == "poly4d" and self.pieces is not None and self.pieces > crazyflie.POLY4D_MAX:
            raise InputError("pieces", f"at most {crazyflie.POLY4D_MAX} poly4d pieces fit the Crazyflie's {crazyflie.MEMORY:,}-byte "
                             f"trajectory memory ({crazyflie.POLY4D_PIECE} bytes each), got {self.pieces}: encoding 'compressed' "
                             f"holds up to {crazyflie.COMPRESSED_MAX}")  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        return dump(self)

    @classmethod
    def from_dict(cls, data: Any) -> ExportOptions:
        return build(cls, data, "")


@dataclass(frozen=True)
class Fit:
    """The room fit: positions p' = centre + s (p − centre0) (z about the ground), time t' = τ t."""

    scale: float
    time_scale: float
    centre: np.ndarray  # (3,) the design's centre that maps to the room's (x, y; z = 0)

    def apply(self, ref: np.ndarray) -> np.ndarray:
        """Planned references (…, n, 4, 5) at t, as the fitted path's (…, n, 3, 4) value and first 3 derivatives at τ t."""
        out = ref[..., :3, :4] * self.scale
        out[..., :3, 0] -= self.scale * self.centre
        return out / self.time_scale ** np.arange(4)


@dataclass(frozen=True)
class Export:
    """An export: its files (name → bytes, the zip's contents) and its summary."""

    files: dict[str, bytes]
    summary: dict[str, Any]

    def summary_bytes(self) -> bytes:
        return json.dumps(self.summary, indent=2).encode()

    def zip_bytes(self) -> bytes:
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:  # (level 6: 1.3 s of a 3.4 s export, for 5 % less)
            for name, data in self.files.items():
                z.writestr(name, data)
        return buf.getvalue()


Path = Callable[[np.ndarray], np.ndarray]
"""Every drone's planned reference at times t (s): (n_t, n, 4, 5), as ``tracks.evaluate``."""


def path_of(scenario: Scenario) -> Path:
    """The planned path of a scenario, its terms (and plan) built once."""
    pl = plan(scenario)
    if pl is not None:
        return pl.evaluate
    terms, lag = formation_terms(scenario, scenario.formation)
    return lambda t: evaluate(terms, t, lag)


def planned_path(scenario: Scenario, t: np.ndarray) -> np.ndarray:
    """Every drone's planned reference at times ``t`` (s): (n_t, n, 4, 5), as ``tracks.evaluate``."""
    return path_of(scenario)(t)


def fit_room(scenario: Scenario, options: ExportOptions, path: Path | None = None) -> Fit:
    """The scale and time stretch that fit the design into ``options.room`` within its speed limits."""
    if options.room is None and options.max_speed is None and options.max_acceleration is None:
        return Fit(1.0, 1.0, np.zeros(3))  # the design as it is
    t = _grid(scenario.duration, FIT_RATE, scenario.n_drones)
    ref = (path or path_of(scenario))(t)
    pos = ref[:, :, :3, 0]
    lo, hi = pos.min(axis=(0, 1)), pos.max(axis=(0, 1))
    centre = np.zeros(3)  # without a room the design stays where it is
    scale = 1.0
    if options.room is not None:
        centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, min(lo[2], 0.0)])  # (a design below ground is lifted)
        room = np.array(options.room, dtype=float)
        extent = np.array([hi[0] - lo[0], hi[1] - lo[1], max(hi[2], 0.0) - centre[2]])
        limits = [room[i] / extent[i] for i in range(3) if extent[i] > 1e-12]
        scale = min([1.0, *limits])
    tau = 1.0
    speed = float(np.linalg.norm(ref[:, :, :3, 1], axis=2).max())
    acc = float(np.linalg.norm(ref[:, :, :3, 2], axis=2).max())
    if options.max_speed is not None:
        tau = max(tau, scale * speed / options.max_speed)
    if options.max_acceleration is not None:
        tau = max(tau, math.sqrt(scale * acc / options.max_acceleration))
    return Fit(float(scale), float(tau), centre)


def _hermite_matrix() -> np.ndarray:
    """The inverse of the conditions on u⁴ … u⁷ at u = 1: p⁽ᵈ⁾(1), d = 0..3."""
    M = np.array([[math.factorial(k) / math.factorial(k - d) for k in range(4, 8)] for d in range(4)])
    return np.linalg.inv(M)


HERMITE_INV = _hermite_matrix()
FACT = np.array([1.0, 1.0, 2.0, 6.0])


def hermite_pieces(knots: np.ndarray, jets: np.ndarray) -> np.ndarray:
    """Degree-7 pieces through value and first 3 derivatives at the knots.

    ``knots`` (m + 1,) s; ``jets`` (m + 1, …, 4) per knot the derivatives of order 0..3 (any
    channels between). Returns (m, …, 8) ascending power coefficients in each piece's local time.
    Solved in u = τ/T ∈ [0, 1] (one matrix for every piece: well conditioned at any T)."""
    T = np.diff(knots).reshape((-1,) + (1,) * (jets.ndim - 1))
    scale = T ** np.arange(4)
    a = jets[:-1] * scale / FACT  # the low coefficients in u: p⁽ᵈ⁾(0) / d!
    b = jets[1:] * scale
    at1 = np.zeros_like(b)  # the low part's derivatives at u = 1
    for d in range(4):
        for k in range(d, 4):
            at1[..., d] += a[..., k] * math.factorial(k) / math.factorial(k - d)
    high = (b - at1) @ HERMITE_INV.T
    coeffs_u = np.concatenate([a, high], axis=-1)
    return coeffs_u / T ** np.arange(8)


def eval_pieces(knots: np.ndarray, coeffs: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Values of the pieces (m, c, k) (ascending powers) at times ``t``: (n_t, c)."""
    p = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, knots.shape[0] - 2)
    u = t - knots[p]
    powers = u[:, None] ** np.arange(coeffs.shape[-1])[None, :]
    return np.einsum("tck,tk->tc", coeffs[p], powers)


# Bernstein from power coefficients in u ∈ [0, 1]: control point i = Σ_{k ≤ i} C(i, k) / C(7, k) b_k
TO_BEZIER = np.array([[math.comb(i, k) / math.comb(7, k) if k <= i else 0.0 for k in range(8)] for i in range(8)])


def bezier_points(coeffs: np.ndarray, T: np.ndarray | float) -> np.ndarray:
    """The 8 Bézier control points of degree-7 pieces (…, c, 8) on [0, T] (T broadcast over …): (…, 8, c)."""
    b = coeffs * np.asarray(T)[..., None, None] ** np.arange(8)  # in u = t / T ∈ [0, 1]
    return np.swapaxes(b @ TO_BEZIER.T, -1, -2)


def colours(n: int) -> np.ndarray:
    """(n, 3) RGB 0..255: hues spread around the wheel, drone 0 red."""
    return np.array([[round(255 * c) for c in colorsys.hsv_to_rgb(j / max(n, 1), 0.85, 1.0)] for j in range(n)], dtype=int)


def _knots(duration: float, pieces: int) -> np.ndarray:
    return np.linspace(0.0, duration, pieces + 1)


CHUNK = 50_000  # drone-samples of the planned path evaluated at once (its (…, 4, 5) temporaries stay small)


def _fitted(path: Path, n: int, fit: Fit, t_out: np.ndarray, orders: int = 4) -> np.ndarray:
    """The fitted path's (n_t, n, 3, orders) value and derivatives at exported times ``t_out``
    (s, after the stretch), evaluated a chunk of times at a time."""
    out = np.empty((t_out.shape[0], n, 3, orders))
    step = max(1, CHUNK // n)
    for k in range(0, t_out.shape[0], step):
        part = t_out[k : k + step]
        out[k : k + step] = fit.apply(path(part / fit.time_scale))[..., :orders]
    return out


UNSAFE = SAFETY_CODES
"""The warning codes that make a flight unsafe to export (``metrics.SAFETY_CODES``: not_settled and the export's own notes do not)."""
DEVIATION_LIMIT = 0.02  # m: past it the summary warns that the curves do not fly the plan
CLIMB_SPEED = 0.5  # m/s: the added take-off's and landing's average vertical speed (faster lands below the ground when flown)
MIN_GROUND_SECONDS = 6.0


def grounded(scenario: Scenario, ground: str = "add") -> tuple[Scenario, dict[str, list[float]]]:
    """The scenario as a show flies it: from the ground and back. Without a take-off (landing) it
    gets one (``ground`` "add": the times, s, returned) or is refused (``ground`` "refuse")."""
    missing = [name for name in ("takeoff", "landing") if getattr(scenario, name) is None]
    if not missing:
        return scenario, {}
    if ground == "refuse":
        raise InputError(missing[0], f"the design has no {' and no '.join(missing)}: a show begins and ends on the ground; "
                                     "add them to the design, or export with ground 'add'")  # fmt: skip
    path = path_of(scenario)
    added: dict[str, list[float]] = {}
    changes: dict[str, Any] = {}
    climbed = 0.0 if scenario.takeoff is None else scenario.takeoff.duration  # when the take-off ends
    if scenario.takeoff is None:
        d = max(MIN_GROUND_SECONDS, math.ceil(float(path(np.array([0.0]))[0, :, 2, 0].max()) / CLIMB_SPEED))
        changes["takeoff"] = Takeoff(duration=float(d))
        added["takeoff"] = [0.0, float(d)]
        climbed = float(d)
    if scenario.landing is None:  # after the design's end, and never before the take-off has ended
        at = max(scenario.duration, climbed)
        d = max(MIN_GROUND_SECONDS, math.ceil(float(path(np.array([at]))[0, :, 2, 0].max()) / CLIMB_SPEED))
        changes["landing"] = Landing(at=at, duration=float(d))
        changes["duration"] = at + d
        added["landing"] = [at, at + d]
    try:
        return replace(scenario, **changes), added
    except InputError as exc:
        raise InputError(exc.field, f"adding {' and '.join(missing)} to export the design: {exc.message}") from None


def _safe_ms(d: int) -> bool:
    """Whether a piece of d ms stays d ms through the tools' own conversions: skybrush-server's
    ``floor(round(t1 - t0, 3) * 1000)`` and cflib's ``int(duration * 1000)`` (about 1 % of values lose 1 ms)."""
    s = d / 1000
    return math.floor(round(s, 3) * 1000) == d and int(s * 1000.0) == d


def _ms_knots(duration: float, pieces: int) -> np.ndarray:
    """Knots (s) on whole milliseconds that every piece keeps through the tools' conversions; the
    last at most a few ms before ``duration``."""
    k = np.round(np.linspace(0, int(math.floor(duration * 1000 + 1e-6)), pieces + 1)).astype(np.int64)
    for i in range(1, pieces + 1):
        while not _safe_ms(int(k[i] - k[i - 1])):
            k[i] -= 1
    return k / 1000.0


def _too_long(options: ExportOptions, fit: Fit, duration: float, pieces: int) -> tuple[str, str]:
    """The field and message for a show longer than a Crazyflie holds: ``pieces`` compressed
    pieces (what its memory takes of this show), each at most MAX_PIECE_MS."""
    most = pieces * crazyflie.MAX_PIECE_MS / 1000
    if fit.time_scale > 1.0:
        field = "max_speed" if options.max_speed is not None else "max_acceleration"
        why = f"the show lasts {duration:.6g} s once max_speed / max_acceleration stretch it ×{fit.time_scale:.4g}"
        fix = f"allow a higher {field} (time stretched at most ×{fit.time_scale * most / duration:.4g}) or a shorter design"
    else:
        field, why, fix = "duration", f"the show lasts {duration:.6g} s", "shorten the design"
    return field, (f"{why}: a Crazyflie's {crazyflie.MEMORY:,}-byte memory holds it in {pieces} compressed pieces, and a "
                   f"piece lasts at most {crazyflie.MAX_PIECE_MS / 1000:g} s, so at most {most:.6g} s of this show; {fix}")


def _unsafe(warnings: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [w for w in warnings if w["code"] in UNSAFE]


def _warnings(flight: Flight) -> list[dict[str, Any]]:
    return [{"code": w.code, "message": w.message, "drones": list(w.drones)} for w in flight.metrics.warnings]


def export(scenario: Scenario, options: ExportOptions | None = None, *, flight: Flight | None = None) -> Export:
    """Export ``scenario``'s planned paths in ``options.format`` (see the module's text), with the
    flight's safety check (``flight``: one already flown, else the scenario is flown) in the
    summary. A design without take-off or landing gets them (``options.ground``); one whose flight
    is not safe raises ``UnsafeExport`` unless ``options.allow_unsafe``."""
    options = options or ExportOptions()
    scenario, added = grounded(scenario, options.ground)
    if added or flight is None or flight.scenario != scenario:
        flight = run(scenario)
    unsafe = _unsafe(_warnings(flight))
    if unsafe and not options.allow_unsafe:
        raise UnsafeExport(unsafe, added)  # (before the fitting's work)
    path = path_of(scenario)
    fit = fit_room(scenario, options, path)
    n = scenario.n_drones
    duration = scenario.duration * fit.time_scale
    files: dict[str, bytes] = {}
    names = [f"cf{j + 1}" for j in range(n)]
    ground = ground_positions(scenario)
    home = (ground - fit.centre) * fit.scale
    deviation = np.zeros(n)
    pieces_used = 0
    notes: list[str] = []  # what the export's bounds changed
    memory: dict[str, Any] | None = None
    segment, csv_rate = options.segment, options.csv_rate
    if options.format == "skyc" and n * duration / segment > MAX_SEGMENTS:
        segment = n * duration / MAX_SEGMENTS
        notes.append(f"segments of {segment:.3g} s instead of {options.segment:g} s: {n} drones × {duration:g} s stay within "
                     f"{MAX_SEGMENTS:,} segments")  # fmt: skip
    if options.format in SAMPLED and n * duration * csv_rate > MAX_ROWS:
        csv_rate = MAX_ROWS / (n * duration)
        notes.append(f"rows at {csv_rate:.3g} Hz instead of {options.csv_rate:g} Hz: {n} drones × {duration:g} s stay within "
                     f"{MAX_ROWS:,} rows")  # fmt: skip
    if options.format in ("crazyflie", "skyc"):
        compressed = options.format == "skyc" or options.encoding == "compressed"
        if options.format == "crazyflie":
            m = options.pieces or (crazyflie.COMPRESSED_MAX if compressed else crazyflie.POLY4D_MAX)
            if compressed and duration * 1000 / m > crazyflie.MAX_PIECE_MS:
                raise InputError("pieces", f"a compressed piece lasts at most {crazyflie.MAX_PIECE_MS / 1000:g} s: {duration:g} s "
                                 f"need at least {math.ceil(duration * 1000 / crazyflie.MAX_PIECE_MS)} pieces")  # fmt: skip
        else:
            m = max(1, math.ceil(duration / segment - 1e-9))
        while True:  # (skyc: fewer, longer segments until every drone's show fits its Crazyflie)
            knots = _ms_knots(duration, m) if compressed else _knots(duration, m)
            jets = _fitted(path, n, fit, knots)  # (m + 1, n, 3, 4)
            every = hermite_pieces(knots, jets)  # (m, n, 3, 8)
            cps = bezier_points(np.swapaxes(every, 0, 1), np.diff(knots)) if compressed else None  # (n, m, 8, 3)
            blobs = []
            if cps is not None:
                ms = np.round(np.diff(knots) * 1000).astype(np.int64)
                if int(ms.max()) > crazyflie.MAX_PIECE_MS:  # (skyc: memory allows only m pieces, each too long)
                    raise InputError(*_too_long(options, fit, duration, m))
                try:
                    blobs = [crazyflie.compressed(jets[0, j, :, 0], ms, cps[j]) for j in range(n)]
                except ValueError as exc:
                    raise InputError("room" if options.room is None else "format", f"{exc}: fit the design into a room (room)") from None
                worst = max(len(b) for b in blobs)
                if options.format == "skyc" and worst > crazyflie.MEMORY and m > 1:
                    fixed = crazyflie.COMPRESSED_START + crazyflie.COMPRESSED_END
                    m = min(m - 1, int(m * (crazyflie.MEMORY - fixed) / (worst - fixed)))
                    continue
            break
        if options.format == "skyc" and m < math.ceil(duration / segment - 1e-9):
            notes.append(f"segments of {duration / m:.3g} s instead of {segment:g} s: so that each Crazyflie's "
                         f"{crazyflie.MEMORY:,}-byte trajectory memory holds its show (compressed, as Skybrush uploads it)")  # fmt: skip
        duration = float(knots[-1])
        per_piece = max(8, min(CHECK_PER_PIECE, MAX_POINTS // (m * n)))
        t_check = np.linspace(0.0, duration, m * per_piece + 1)
        want = _fitted(path, n, fit, t_check, 2)  # (…, 3, 2): position and velocity
        h = duration / (t_check.shape[0] - 1)
        pieces_used = m
        drones = []
        sizes = [len(b) for b in blobs] if blobs else [crazyflie.poly4d_bytes(m)] * n
        memory = {"encoding": "compressed" if compressed else "poly4d", "capacity": crazyflie.MEMORY, "bytes": max(sizes),
                  "bytes_per_drone": sizes, "fits": max(sizes) <= crazyflie.MEMORY}  # fmt: skip
        for j in range(n):
            coeffs = every[:, j]
            got = eval_pieces(knots, coeffs, t_check)
            slope = eval_pieces(knots, coeffs[..., 1:] * np.arange(1, 8), t_check)
            # between samples h apart the distance grows at most by h/2 · its largest rate: a bound, not a sample
            deviation[j] = float(np.linalg.norm(got - want[:, j, :, 0], axis=1).max()
                                 + h / 2 * np.linalg.norm(slope - want[:, j, :, 1], axis=1).max())
            if options.format == "crazyflie" and not compressed:
                rows = ["Duration," + ",".join(f"{c}^{k}" for c in ("x", "y", "z", "yaw") for k in range(8))]
                for p in range(m):
                    vals = [knots[p + 1] - knots[p], *coeffs[p].reshape(-1), *([0.0] * 8)]  # ψ_r = 0 on every track
                    rows.append(",".join(repr(float(v)) for v in vals))
                files[f"{names[j]}.csv"] = ("\n".join(rows) + "\n").encode()
            elif options.format == "crazyflie":
                assert cps is not None
                files[f"{names[j]}.bin"] = blobs[j]
                files[f"{names[j]}.json"] = json.dumps(crazyflie.cflib_args(jets[0, j, :, 0], ms, cps[j])).encode()
            else:
                assert cps is not None
                cp = cps[j].tolist()  # (m, 8, 3)
                ends = knots[1:].tolist()
                points: list[list[Any]] = [[0.0, jets[0, j, :, 0].tolist(), []]]
                points += [[ends[p], cp[p][7], cp[p][1:7]] for p in range(m)]
                drones.append({"type": "generic", "settings": {
                    "name": names[j], "home": [float(v) for v in home[j]], "startYaw": 0.0,
                    "landAt": [float(v) for v in jets[-1, j, :, 0]],
                    "trajectory": {"version": 1, "points": points, "takeoffTime": 0.0, "landingTime": float(duration)}}})  # fmt: skip
        if compressed:
            deviation = deviation + 1e-3 * math.sqrt(3)  # the control points' truncation to whole mm
        if options.format == "crazyflie":
            files["crazyflies.yaml"] = crazyflies_yaml(names, home, options.drones_per_radio).encode()
        else:
            lim = scenario.limits
            altitude, speed_xy, speed_z, acc = _peaks(path, scenario, fit)
            show = {
                "version": 1,
                "settings": {"cues": {"version": 1, "items": [{"time": 0.0, "name": "start"}]},
                             "validation": {"maxAltitude": altitude, "maxVelocityXY": speed_xy,
                                            "maxVelocityZ": speed_z, "maxAcceleration": acc,
                                            "minDistance": lim.safety_distance * fit.scale}},  # fmt: skip
                "swarm": {"drones": drones},
                "environment": {"type": "indoor" if options.room is not None else "outdoor"},
                "meta": {"title": scenario.description[:200] or "formation-designer export"},
                "media": {},
            }
            files["show.json"] = json.dumps(show).encode()
    else:
        k = int(math.floor(duration * csv_rate + 1e-9))
        t_rows = np.arange(k + 1) / csv_rate
        if t_rows[-1] < duration - 1e-9:
            t_rows = np.append(t_rows, duration)
        rows_pos = _fitted(path, n, fit, t_rows, 1)[..., 0]
        t_check = np.linspace(0.0, duration, (t_rows.shape[0] - 1) * max(2, min(16, MAX_POINTS // (t_rows.shape[0] * n))) + 1)
        want = _fitted(path, n, fit, t_check, 2)  # (…, n, 3, 2): position and velocity
        h = duration / (t_check.shape[0] - 1)
        row = np.clip(np.searchsorted(t_rows, t_check, side="right") - 1, 0, t_rows.shape[0] - 2)  # the row interval after each check
        rgb = colours(n)
        pieces_used = t_rows.shape[0]
        for j in range(n):
            got = np.column_stack([np.interp(t_check, t_rows, rows_pos[:, j, c]) for c in range(3)])
            slope = (np.diff(rows_pos[:, j], axis=0) / np.diff(t_rows)[:, None])[row]  # the straight line's velocity
            # as for the pieces: between checks h apart the distance grows at most by h/2 · its largest rate
            deviation[j] = float(np.linalg.norm(got - want[:, j, :, 0], axis=1).max()
                                 + h / 2 * np.linalg.norm(slope - want[:, j, :, 1], axis=1).max())
            if options.format == "skybrush-csv":
                lines = ["Time_msec,x,y,z,Red,Green,Blue"]
                r, g, b = (int(v) for v in rgb[j])
                for q, tq in enumerate(t_rows):
                    x, y, z = rows_pos[q, j]
                    lines.append(f"{round(tq * 1000)},{x:.4f},{y:.4f},{z:.4f},{r},{g},{b}")
                files[f"{names[j]}.csv"] = ("\n".join(lines) + "\n").encode()
        deviation = deviation + 0.5e-4 * math.sqrt(3)  # the positions' rounding to 0.1 mm
        if options.format == "vviz":
            files["show.vviz"] = vviz(scenario.description, t_rows, rows_pos, csv_rate)
    summary = _summary(path, scenario, options, flight, fit, duration, deviation, pieces_used, names)
    summary["warnings"] += [{"code": "bounded", "message": note, "drones": []} for note in notes]
    summary["memory"] = memory
    summary["ground"] = added
    if options.format == "crazyflie":
        summary["radio"] = {"drones_per_radio": options.drones_per_radio, "radios": math.ceil(n / options.drones_per_radio),
                            "uris": [crazyflie.uri(j, options.drones_per_radio) for j in range(n)]}  # fmt: skip
    if summary["max_deviation"] > DEVIATION_LIMIT:
        summary["warnings"].append({"code": "deviation", "message": f"the exported curves stray up to {1000 * summary['max_deviation']:.1f} mm "
                                    f"from the planned paths (more than {1000 * DEVIATION_LIMIT:g} mm): use more or shorter pieces"
                                    + (" (encoding compressed holds 90)" if options.format == "crazyflie" else ""), "drones": []})  # fmt: skip
    if memory is not None and not memory["fits"]:
        summary["warnings"].append({"code": "memory", "message": f"needs {memory['bytes']:,} bytes of the Crazyflie's "
                                    f"{crazyflie.MEMORY:,}-byte trajectory memory", "drones": []})  # fmt: skip
    unsafe = _unsafe(summary["warnings"])
    if unsafe and not options.allow_unsafe:
        raise UnsafeExport(unsafe, added)  # (the room fit's own separation check)
    summary["safe"] = not unsafe
    if unsafe:
        summary["warnings"].insert(0, {"code": "unsafe", "message": "exported although its flight is not safe (allow_unsafe): "
                                       + "; ".join(w["message"] for w in unsafe), "drones": []})  # fmt: skip
    if options.format != "skybrush-csv":  # (Skybrush Studio reads every member of the zip as a drone's CSV: the summary goes beside it)
        files["summary.json"] = json.dumps(summary, indent=2).encode()
    return Export(files=files, summary=summary)


def vviz(title: str, t: np.ndarray, pos: np.ndarray, rate: float) -> bytes:
    """The VVIZ 1.0 file (Finale 3D's drone show interchange format, as its specification and Verge
    Aero's describe it) of positions ``pos`` (n_t, n, 3) at times ``t`` (s, from 0; every step
    1/``rate`` but perhaps the last): per drone its home (the position at t = 0) and an
    ``agentTraversal`` of frames whose dx, dy, dz add up to its position and whose time is the
    frame before's plus dt (the default 1/defaultPositionRate written only where it differs; the
    first frame, at home, has none). The frame ``ogl`` (X right, Y up, Z towards the viewer) is
    ours turned (right-handed kept): X = x (east), Y = z (up), Z = −y (south). Positions in m,
    rounded to 0.1 mm before they are differenced, so that the deltas add up to the rounded
    position exactly (no drift along a long show). No colours (``payloadDescription`` is optional)."""
    q = np.round(np.stack([pos[..., 0], pos[..., 2], -pos[..., 1]], axis=-1) * 1e4).astype(np.int64)  # (n_t, n, 3), 0.1 mm
    steps = (np.diff(q, axis=0) / 1e4).transpose(1, 0, 2).tolist()  # per drone its frames' (dx, dy, dz), m
    dts = np.diff(t)
    odd = {k: round(float(dts[k]), 6) for k in np.flatnonzero(np.abs(dts - 1.0 / rate) > 1e-9).tolist()}  # frames whose dt is written
    homes = (q[0] / 1e4).tolist()
    performances = []
    for j, home in enumerate(homes):
        frames: list[dict[str, float]] = [{"dx": 0.0, "dy": 0.0, "dz": 0.0}]
        for k, (dx, dy, dz) in enumerate(steps[j]):
            frames.append({"dt": odd[k], "dx": dx, "dy": dy, "dz": dz} if k in odd else {"dx": dx, "dy": dy, "dz": dz})
        performances.append({"id": j, "agentDescription": {"homeX": home[0], "homeY": home[1], "homeZ": home[2],
                                                           "agentTraversal": frames}})  # fmt: skip
    show = {"version": "1.0", "performanceName": title[:200] or "formation-designer export", "coordinateFrame": "ogl",
            "defaultPositionRate": rate, "defaultColorRate": rate, "timeOffsetSecs": 0.0, "performances": performances}  # fmt: skip
    return json.dumps(show, separators=(",", ":")).encode()


def crazyflies_yaml(names: list[str], home: np.ndarray, per_radio: int) -> str:
    """Crazyswarm2's ``crazyflies.yaml`` in the form of its own template (fileversion 3): every
    drone enabled, its URI, its start on the ground, of type cf21; the template's robot type and
    settings for all (the high-level commander on, Kalman estimator, Mellinger controller)."""
    lines = ["# written by formation-designer: Crazyswarm2's crazyflie/config/crazyflies.yaml (fileversion 3)", "fileversion: 3", "",
             "robots:"]  # fmt: skip
    for j, name in enumerate(names):
        x, y, z = (float(v) for v in home[j])
        lines += [f"  {name}:", "    enabled: true", f"    uri: {crazyflie.uri(j, per_radio)}",
                  f"    initial_position: [{x!r}, {y!r}, {z!r}]", "    type: cf21"]  # fmt: skip
    lines += ["", "robot_types:", "  cf21:", "    motion_capture:", '      tracking: "librigidbodytracker"',
              "      marker: default_single_marker", "      dynamics: default", "    big_quad: false", "    battery:",
              "      voltage_warning: 3.8", "      voltage_critical: 3.7", "", "all:", "  firmware_logging:", "    enabled: true",
              "    default_topics:", "      pose:", "        frequency: 10", "      status:", "        frequency: 1",
              "  firmware_params:", "    commander:", "      enHighLevel: 1", "    stabilizer:", "      estimator: 2",
              "      controller: 2", "    locSrv:", "      extPosStdDev: 0.001", "      extQuatStdDev: 0.05",
              '  reference_frame: "world"', "  broadcasts:", "    num_repeats: 15", "    delay_between_repeats_ms: 1"]  # fmt: skip
    return "\n".join(lines) + "\n"


def _peaks(path: Path, scenario: Scenario, fit: Fit) -> tuple[float, float, float, float]:
    """The fitted path's highest altitude (m), horizontal and vertical speed (m/s) and acceleration (m/s²), at 50 Hz."""
    t = _grid(scenario.duration, 50, scenario.n_drones)
    ref = fit.apply(path(t))
    v = ref[:, :, :, 1]
    return (float(ref[:, :, 2, 0].max()), float(np.linalg.norm(v[:, :, :2], axis=2).max()), float(np.abs(v[:, :, 2]).max()),
            float(np.linalg.norm(ref[:, :, :, 2], axis=2).max()))  # fmt: skip


def _summary(path: Path, scenario: Scenario, options: ExportOptions, flight: Flight, fit: Fit, duration: float,
             deviation: np.ndarray, pieces: int, names: list[str]) -> dict[str, Any]:  # fmt: skip
    m = flight.metrics
    t = _grid(duration, 20, scenario.n_drones)
    pos = _fitted(path, scenario.n_drones, fit, t, 1)[..., 0]
    close = np.empty(scenario.n_drones, dtype=np.int64)
    d_min = float(separation.min_separation(np.ascontiguousarray(pos), pos.shape[0], scenario.limits.safety_distance, close)[0])
    warnings = _warnings(flight)
    if fit.scale < 1.0 and d_min < scenario.limits.safety_distance:
        warnings.append({"code": "separation", "message": f"fitted into the room (scale {fit.scale:.3g}) the planned paths come within "
                         f"{d_min:.3f} m of each other, under the safety distance {scenario.limits.safety_distance:g} m", "drones": []})  # fmt: skip
    start_z = float(pos[0, :, 2].max())
    if start_z > 0.05:
        warnings.append({"code": "starts_in_the_air", "message": f"the planned paths start in the air (up to {start_z:.2f} m): "
                         "fly a take-off to the first point first, or add a take-off to the design (takeoff)", "drones": []})  # fmt: skip
    return {
        "format": options.format,
        "drones": names,
        "n_drones": scenario.n_drones,
        "duration": duration,
        "pieces_per_drone": pieces,
        "max_deviation": float(deviation.max()),
        "deviation_per_drone": [float(d) for d in deviation],
        "fit": {"scale": fit.scale, "time_scale": fit.time_scale, "room": None if options.room is None else list(options.room),
                "centre": [float(c) for c in fit.centre]},  # fmt: skip
        "planned_min_separation": None if not math.isfinite(d_min) else d_min,
        "flight": {"model": flight.result.model.value, "status": flight.result.status, "message": flight.result.message},
        "transitions": [{"name": tc.name, "start": tc.start, "end": tc.end, "safe": tc.safe, "min_separation": tc.min_separation,
                         "pair": None if tc.pair is None else list(tc.pair), "time": tc.time} for tc in m.transitions],  # fmt: skip
        "warnings": warnings,
        "options": options.to_dict(),
    }


__all__ = ["FORMATS", "MAX_PIECES", "Export", "ExportOptions", "Fit", "export", "planned_path", "fit_room", "hermite_pieces",
           "eval_pieces", "bezier_points"]  # fmt: skip
