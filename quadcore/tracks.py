"""Reference tracks (thesis §4, eqs. 46 and 49, plus a figure-eight, a helix and a line).

Every track is written as exact *terms*: for each channel c ∈ (x, y, z, ψ),

    r_c(τ) = a₀ + a₁ τ + Σ_k (α_k cos ω_k τ + β_k sin ω_k τ),

so all derivatives up to 4th order are exact (the controller needs x_r⁽⁴⁾, y_r⁽⁴⁾). A track
knows nothing of controllers or formations: it maps a *lateral offset* δ (m, one per drone) to
terms; the formation supplies δ, the time lag and the height offset. ψ_r = 0 on every track.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from . import _kernels
from .errors import InputError

N_POWERS = 2  # polynomial part a₀ + a₁ τ


@dataclass(frozen=True)
class TrackTerms:
    """Terms of n drones' references. poly (n, 4, 2), cos_amp and sin_amp (n, 4, K) in m or rad;
    freqs (K,) rad/s. Channel order (x, y, z, ψ)."""

    poly: np.ndarray
    cos_amp: np.ndarray
    sin_amp: np.ndarray
    freqs: np.ndarray

    @classmethod
    def zeros(cls, n: int, freqs: list[float]) -> "TrackTerms":
        k = len(freqs)
        return cls(
            poly=np.zeros((n, 4, N_POWERS)),
            cos_amp=np.zeros((n, 4, k)),
            sin_amp=np.zeros((n, 4, k)),
            freqs=np.asarray(freqs, dtype=float).reshape(k),
        )


def evaluate(terms: TrackTerms, t: np.ndarray, lag: np.ndarray | None = None) -> np.ndarray:
    """Reference derivatives of every drone at times ``t`` (s), evaluated at τ = t − lag.

    Returns
    -------
    (n_t, n_drones, 4, 5) array: channel (x, y, z, ψ), derivative order 0..4.
    """
    t = np.ascontiguousarray(np.atleast_1d(t), dtype=float)
    n = terms.poly.shape[0]
    lag = np.zeros(n) if lag is None else np.ascontiguousarray(lag, dtype=float)
    out = np.empty((t.shape[0], n, 4, 5))
    _kernels.reference_grid(terms.poly, terms.cos_amp, terms.sin_amp, terms.freqs, lag, t, out)
    return out


def _param(default: float, unit: str, lo: float, hi: float, doc: str, *, lo_open: bool = False):
    return field(default=default, metadata={"unit": unit, "min": lo, "max": hi, "doc": doc, "lo_open": lo_open})


@dataclass(frozen=True)
class Track:
    """Common parameters. ``radius`` χ (m), ``angular_speed`` ω (rad/s), ``height`` h (m)."""

    kind: ClassVar[str] = ""
    title: ClassVar[str] = ""
    offset_meaning: ClassVar[str] = ""
    uses: ClassVar[tuple[str, ...]] = ("radius", "angular_speed", "height")

    radius: float = _param(8.0, "m", 0.0, 500.0, "track radius / amplitude χ", lo_open=True)
    angular_speed: float = _param(0.3, "rad/s", 0.0, 10.0, "angular speed ω along the track", lo_open=True)
    height: float = _param(3.0, "m", -100.0, 500.0, "base flight height h")
    climb_rate: float = _param(0.1, "m/s", -10.0, 10.0, "helix: vertical speed")
    speed: float = _param(1.0, "m/s", 0.0, 30.0, "line: ground speed along x", lo_open=True)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            md = f.metadata
            where = f"track.{f.name}"
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
                raise InputError(where, f"must be a finite number, got {value!r}")
            lo_ok = value > md["min"] if md["lo_open"] else value >= md["min"]
            if not lo_ok or value > md["max"]:
                bracket = "(" if md["lo_open"] else "["
                raise InputError(where, f"must be in {bracket}{md['min']}, {md['max']}] {md['unit']}, got {value}")
            object.__setattr__(self, f.name, float(value))

    def terms(self, offsets: np.ndarray) -> TrackTerms:  # pragma: no cover - abstract
        """Terms for drones with lateral offsets ``offsets`` (n,), m."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, float | str]:
        return {"kind": self.kind, **{name: getattr(self, name) for name in self.uses}}


@dataclass(frozen=True)
class Circle(Track):
    kind: ClassVar[str] = "circle"
    title: ClassVar[str] = "Horizontal circle (eq. 46)"
    offset_meaning: ClassVar[str] = "radius χ + δ: a concentric circle"

    def terms(self, offsets: np.ndarray) -> TrackTerms:
        w = self.angular_speed
        r = self.radius + np.asarray(offsets, dtype=float)
        tt = TrackTerms.zeros(r.shape[0], [w])
        tt.cos_amp[:, 0, 0] = r  # x = R cos ωτ
        tt.sin_amp[:, 1, 0] = r  # y = R sin ωτ
        tt.poly[:, 2, 0] = self.height
        return tt


@dataclass(frozen=True)
class Viviani(Track):
    kind: ClassVar[str] = "viviani"
    title: ClassVar[str] = "3-D circle, Viviani's curve (eq. 49)"
    offset_meaning: ClassVar[str] = "scale χ + δ of x and y; z keeps amplitude χ"

    def terms(self, offsets: np.ndarray) -> TrackTerms:
        w = self.angular_speed
        r = self.radius + np.asarray(offsets, dtype=float)
        tt = TrackTerms.zeros(r.shape[0], [w, 2 * w])
        # x = R cos² ωτ = R/2 + R/2 cos 2ωτ ; y = R cos ωτ sin ωτ = R/2 sin 2ωτ
        tt.poly[:, 0, 0] = r / 2
        tt.cos_amp[:, 0, 1] = r / 2
        tt.sin_amp[:, 1, 1] = r / 2
        # z = h + χ sin ωτ
        tt.poly[:, 2, 0] = self.height
        tt.sin_amp[:, 2, 0] = self.radius
        return tt


@dataclass(frozen=True)
class Lemniscate(Track):
    kind: ClassVar[str] = "lemniscate"
    title: ClassVar[str] = "Figure-eight (lemniscate of Gerono)"
    offset_meaning: ClassVar[str] = "scale χ + δ of the whole figure about its centre"

    def terms(self, offsets: np.ndarray) -> TrackTerms:
        w = self.angular_speed
        r = self.radius + np.asarray(offsets, dtype=float)
        tt = TrackTerms.zeros(r.shape[0], [w, 2 * w])
        # x = R sin ωτ ; y = R sin ωτ cos ωτ = R/2 sin 2ωτ
        tt.sin_amp[:, 0, 0] = r
        tt.sin_amp[:, 1, 1] = r / 2
        tt.poly[:, 2, 0] = self.height
        return tt


@dataclass(frozen=True)
class Helix(Track):
    kind: ClassVar[str] = "helix"
    title: ClassVar[str] = "Helix (climbing circle)"
    offset_meaning: ClassVar[str] = "radius χ + δ: a concentric helix"
    uses: ClassVar[tuple[str, ...]] = ("radius", "angular_speed", "height", "climb_rate")

    def terms(self, offsets: np.ndarray) -> TrackTerms:
        tt = Circle(radius=self.radius, angular_speed=self.angular_speed, height=self.height).terms(offsets)
        tt.poly[:, 2, 1] = self.climb_rate  # z = h + c τ
        return tt


@dataclass(frozen=True)
class Line(Track):
    kind: ClassVar[str] = "line"
    title: ClassVar[str] = "Straight line along x at constant speed"
    offset_meaning: ClassVar[str] = "sideways distance δ in y from the leader's line"
    uses: ClassVar[tuple[str, ...]] = ("height", "speed")

    def terms(self, offsets: np.ndarray) -> TrackTerms:
        d = np.asarray(offsets, dtype=float)
        tt = TrackTerms.zeros(d.shape[0], [])
        tt.poly[:, 0, 1] = self.speed  # x = v τ
        tt.poly[:, 1, 0] = d  # y = δ
        tt.poly[:, 2, 0] = self.height
        return tt


TRACKS: dict[str, type[Track]] = {cls.kind: cls for cls in (Circle, Viviani, Lemniscate, Helix, Line)}
"""The registry: track kind → class. The REST schema and the GUI read it."""


def make_track(kind: str, **params: float) -> Track:
    """A track by kind; parameters it does not use are refused by name."""
    if kind not in TRACKS:
        raise InputError("track.kind", f"unknown track {kind!r}; allowed: {sorted(TRACKS)}")
    cls = TRACKS[kind]
    fields = {f.name for f in dataclasses.fields(cls)}
    for name in params:
        if name not in fields:
            raise InputError(f"track.{name}", f"unknown parameter; allowed: {list(cls.uses)}")
    return cls(**params)


def track_parameters(cls: type[Track]) -> dict[str, dict[str, object]]:
    """Catalog entry of a track: its parameters with default, unit, range and meaning."""
    out = {}
    for f in dataclasses.fields(cls):
        if f.name in cls.uses:
            md = f.metadata
            out[f.name] = {
                "default": f.default,
                "unit": md["unit"],
                "min": md["min"],
                "max": md["max"],
                "min_exclusive": md["lo_open"],
                "description": md["doc"],
            }
    return out
