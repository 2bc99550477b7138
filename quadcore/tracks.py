"""Reference tracks (thesis §4, eqs. 46 and 49, plus a figure-eight, a helix and a line).

Every track is written as exact *terms*: for each channel c ∈ (x, y, z, ψ),

    r_c(τ) = a₀ + a₁ τ + Σ_k (α_k cos ω_k τ + β_k sin ω_k τ),

so all derivatives up to 4th order are exact (the controller needs x_r⁽⁴⁾, y_r⁽⁴⁾). A track
knows nothing of controllers or formations: it maps a *lateral offset* δ (m, one per drone) to
terms; the formation supplies δ, the time lag and the height offset. ψ_r = 0 on every track.

How δ moves a drone is the *offset mode* (``OFFSET_MODES``): ``radius`` (the thesis's: δ is added
to the track's radius χ, eqs. 47–48) or ``normal`` (the curve offset by δ along its horizontal
normal, so neighbours keep their distance). They differ only on Viviani's curve, whose x and y
scale with χ + δ in ``radius`` mode, so that every lateral offset meets where cos ωτ = 0.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .errors import InputError
from .fields import CHOICE, Spec, build, declare, describe, dump, json_schema, validate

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
    def zeros(cls, n: int, freqs: list[float]) -> TrackTerms:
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
    t = np.atleast_1d(np.asarray(t, dtype=float))
    n = terms.poly.shape[0]
    lag = np.zeros(n) if lag is None else np.asarray(lag, dtype=float).reshape(n)
    tau = t[:, None] - lag[None, :]  # (n_t, n)
    out = np.zeros((t.shape[0], n, 4, 5))
    out[..., 0] = terms.poly[None, :, :, 0] + terms.poly[None, :, :, 1] * tau[..., None]
    out[..., 1] = terms.poly[None, :, :, 1]
    for k, w in enumerate(terms.freqs.tolist()):
        cw, sw = np.cos(w * tau)[..., None], np.sin(w * tau)[..., None]
        a, b = terms.cos_amp[None, :, :, k], terms.sin_amp[None, :, :, k]
        v0 = a * cw + b * sw  # a cos wτ + b sin wτ and its derivatives v0, w v1, −w² v0, −w³ v1, w⁴ v0
        v1 = b * cw - a * sw
        out[..., 0] += v0
        out[..., 1] += w * v1
        out[..., 2] -= w * w * v0
        out[..., 3] -= w * w * w * v1
        out[..., 4] += w**4 * v0
    return out


def positions(terms: TrackTerms, t: np.ndarray, lag: np.ndarray) -> np.ndarray:
    """The reference positions only, (n_t, n, 3) m (what :func:`evaluate` gives in ``[..., :3, 0]``,
    without the derivatives and yaw, to rounding). Each harmonic's cos ω(t − lag) and sin ω(t − lag)
    come from the angle-difference identities, so the sines and cosines are taken of the n_t times
    and the n lags, not of every pair. Computed channel by channel with time innermost (numpy's
    loops over a last axis of 3 cost 4x the arithmetic) and returned as a view (n_t, n, 3) of that."""
    t = np.asarray(t, dtype=float)
    lag = np.asarray(lag, dtype=float)
    tau = t[None, :] - lag[:, None]  # (n, n_t)
    out = np.empty((3, lag.shape[0], t.shape[0]))
    tmp = np.empty_like(out[0])
    for c in range(3):
        np.multiply(terms.poly[:, c, 1, None], tau, out=out[c])
        out[c] += terms.poly[:, c, 0, None]
    for k, w in enumerate(terms.freqs):
        ct, st = np.cos(w * t)[None, :], np.sin(w * t)[None, :]
        cl, sl = np.cos(w * lag)[:, None], np.sin(w * lag)[:, None]
        cw = ct * cl + st * sl  # cos ω(t − lag), (n, n_t)
        sw = st * cl - ct * sl  # sin ω(t − lag)
        for c in range(3):
            np.multiply(terms.cos_amp[:, c, k, None], cw, out=tmp)
            tmp += terms.sin_amp[:, c, k, None] * sw
            out[c] += tmp
    return out.transpose(2, 1, 0)


OFFSET_MODES: dict[str, str] = {
    "radius": "the thesis's: δ is added to the track's radius χ (Viviani: x and y scale with χ + δ)",
    "normal": "the curve offset by δ along its horizontal normal: neighbours keep their distance",
}
NO_NORMAL = ("'normal' offsets are not available on the {kind} track: its parallel curve has no exact form as a "
             "finite sum of harmonics (the controller needs exact 4th derivatives); use 'radius'")  # fmt: skip

RADIUS: dict[str, Any] = dict(unit="m", doc="track radius / amplitude χ", min=0.0, max=500.0, min_exclusive=True,
                              label="χ radius", ui=(0.5, 30.0, 0.1))  # fmt: skip
ANGULAR_SPEED: dict[str, Any] = dict(unit="rad/s", doc="angular speed ω along the track", min=0.0, max=10.0, min_exclusive=True,
                                     label="ω", ui=(0.02, 2.0, 0.01))  # fmt: skip
HEIGHT: dict[str, Any] = dict(unit="m", doc="base flight height h", min=-100.0, max=500.0, label="Height h", ui=(0.0, 40.0, 0.1))
CLIMB_RATE: dict[str, Any] = dict(unit="m/s", doc="vertical speed of the helix", min=-10.0, max=10.0, label="Helix climb", ui=(-2.0, 2.0, 0.05))
SPEED: dict[str, Any] = dict(unit="m/s", doc="ground speed along x", min=0.0, max=30.0, min_exclusive=True, label="Line speed", ui=(0.1, 10.0, 0.1))
"""The track parameters, each declared once and used by every kind that has it."""


@dataclass(frozen=True)
class Track:
    """A reference track; each kind declares only the parameters it has (``fields.declare``)."""

    kind: ClassVar[str] = ""
    title: ClassVar[str] = ""
    offset_meaning: ClassVar[str] = ""
    normal_offsets: ClassVar[bool] = True  # whether offset_mode "normal" has an exact form here

    def __post_init__(self) -> None:
        validate(self, "track.")

    def terms(self, offsets: np.ndarray, mode: str = "radius") -> TrackTerms:  # pragma: no cover - abstract
        """Terms for drones with lateral offsets ``offsets`` (n,), m, applied as ``mode``."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, **dump(self)}


@dataclass(frozen=True)
class _Periodic(Track):
    """Parameters of the periodic tracks: radius χ (m), angular speed ω (rad/s), height h (m)."""

    radius: float = declare(8.0, **RADIUS)
    angular_speed: float = declare(0.3, **ANGULAR_SPEED)
    height: float = declare(3.0, **HEIGHT)


@dataclass(frozen=True)
class Circle(_Periodic):
    """Horizontal circle (eq. 46)."""

    kind: ClassVar[str] = "circle"
    title: ClassVar[str] = "Horizontal circle (eq. 46)"
    offset_meaning: ClassVar[str] = "radius χ + δ: a concentric circle (both modes)"

    def terms(self, offsets: np.ndarray, mode: str = "radius") -> TrackTerms:
        w = self.angular_speed
        r = self.radius + np.asarray(offsets, dtype=float)
        tt = TrackTerms.zeros(r.shape[0], [w])
        tt.cos_amp[:, 0, 0] = r  # x = R cos ωτ
        tt.sin_amp[:, 1, 0] = r  # y = R sin ωτ
        tt.poly[:, 2, 0] = self.height
        return tt


@dataclass(frozen=True)
class Viviani(_Periodic):
    """3-D circle, Viviani's curve (eq. 49)."""

    kind: ClassVar[str] = "viviani"
    title: ClassVar[str] = "3-D circle, Viviani's curve (eq. 49)"
    offset_meaning: ClassVar[str] = ("radius: scale χ + δ of x and y (z keeps amplitude χ), all offsets meet where cos ωτ = 0; "
                                      "normal: the ground circle (centre (χ/2, 0), radius χ/2) grows to radius χ/2 + δ")  # fmt: skip

    def terms(self, offsets: np.ndarray, mode: str = "radius") -> TrackTerms:
        w = self.angular_speed
        d = np.asarray(offsets, dtype=float)
        tt = TrackTerms.zeros(d.shape[0], [w, 2 * w])
        if mode == "normal":
            # x = χ/2 + (χ/2 + δ) cos 2ωτ ; y = (χ/2 + δ) sin 2ωτ: concentric ground circles
            tt.poly[:, 0, 0] = self.radius / 2
            tt.cos_amp[:, 0, 1] = self.radius / 2 + d
            tt.sin_amp[:, 1, 1] = self.radius / 2 + d
        else:
            r = self.radius + d
            # x = R cos² ωτ = R/2 + R/2 cos 2ωτ ; y = R cos ωτ sin ωτ = R/2 sin 2ωτ
            tt.poly[:, 0, 0] = r / 2
            tt.cos_amp[:, 0, 1] = r / 2
            tt.sin_amp[:, 1, 1] = r / 2
        # z = h + χ sin ωτ
        tt.poly[:, 2, 0] = self.height
        tt.sin_amp[:, 2, 0] = self.radius
        return tt


@dataclass(frozen=True)
class Lemniscate(_Periodic):
    """Figure-eight (lemniscate of Gerono)."""

    kind: ClassVar[str] = "lemniscate"
    title: ClassVar[str] = "Figure-eight (lemniscate of Gerono)"
    offset_meaning: ClassVar[str] = "radius: scale χ + δ of the whole figure about its centre; normal: not available"
    normal_offsets: ClassVar[bool] = False  # its parallel curve is no finite sum of harmonics

    def terms(self, offsets: np.ndarray, mode: str = "radius") -> TrackTerms:
        if mode == "normal":
            raise InputError("formation.offset_mode", NO_NORMAL.format(kind=self.kind))
        w = self.angular_speed
        r = self.radius + np.asarray(offsets, dtype=float)
        tt = TrackTerms.zeros(r.shape[0], [w, 2 * w])
        # x = R sin ωτ ; y = R sin ωτ cos ωτ = R/2 sin 2ωτ
        tt.sin_amp[:, 0, 0] = r
        tt.sin_amp[:, 1, 1] = r / 2
        tt.poly[:, 2, 0] = self.height
        return tt


@dataclass(frozen=True)
class Helix(_Periodic):
    """Helix (climbing circle)."""

    kind: ClassVar[str] = "helix"
    title: ClassVar[str] = "Helix (climbing circle)"
    offset_meaning: ClassVar[str] = "radius χ + δ: a concentric helix (both modes)"

    climb_rate: float = declare(0.1, **CLIMB_RATE)

    def terms(self, offsets: np.ndarray, mode: str = "radius") -> TrackTerms:
        tt = Circle(radius=self.radius, angular_speed=self.angular_speed, height=self.height).terms(offsets, mode)
        tt.poly[:, 2, 1] = self.climb_rate  # z = h + c τ
        return tt


@dataclass(frozen=True)
class Line(Track):
    """Straight line along x at constant speed."""

    kind: ClassVar[str] = "line"
    title: ClassVar[str] = "Straight line along x at constant speed"
    offset_meaning: ClassVar[str] = "sideways distance δ in y from the leader's line"

    height: float = declare(3.0, **HEIGHT)
    speed: float = declare(1.0, **SPEED)

    def terms(self, offsets: np.ndarray, mode: str = "radius") -> TrackTerms:
        d = np.asarray(offsets, dtype=float)
        tt = TrackTerms.zeros(d.shape[0], [])
        tt.poly[:, 0, 1] = self.speed  # x = v τ
        tt.poly[:, 1, 0] = d  # y = δ
        tt.poly[:, 2, 0] = self.height
        return tt


TRACKS: dict[str, type[Track]] = {cls.kind: cls for cls in (Circle, Viviani, Lemniscate, Helix, Line)}
"""The registry: track kind → class. The REST schema and the GUI read it."""
DEFAULT_TRACK = "circle"
KIND = Spec(kind=CHOICE, choices=tuple(TRACKS), label="Track", doc="the track's kind; each kind has only its own parameters: "
            + "; ".join(f"{k}: {c.title}" for k, c in TRACKS.items()))  # fmt: skip
"""The declaration of ``track.kind`` (the field that selects the class)."""


def make_track(kind: str, **params: float) -> Track:
    """A track by kind; parameters that kind does not have are refused by name."""
    return track_from_dict({"kind": kind, **params})


def track_from_dict(data: Any, where: str = "track") -> Track:
    """A track from its JSON form ``{"kind": ..., parameters}`` (kind defaults to ``circle``)."""
    if not isinstance(data, Mapping):
        raise InputError(where, f"must be a JSON object, got {type(data).__name__}")
    data = dict(data)
    kind = KIND.check(data.pop("kind", DEFAULT_TRACK), f"{where}.kind")
    return build(TRACKS[kind], data, where)


def tracks_schema() -> dict[str, Any]:
    """JSON Schema of a track: one branch per kind, each with only its own parameters."""
    branches = []
    for kind, cls in TRACKS.items():
        s = json_schema(cls)
        s["properties"] = {"kind": {"const": kind, "description": cls.title}, **s["properties"]}
        if kind != DEFAULT_TRACK:
            s["required"] = ["kind"]
        s["title"] = kind
        branches.append(s)
    return {"oneOf": branches, "description": f"the leader's track, by kind (default {DEFAULT_TRACK!r})"}


def track_catalog() -> dict[str, dict[str, Any]]:
    """Per kind: title, what the lateral offset means, and its parameters (fields.describe)."""
    return {kind: {"title": cls.title, "lateral_offset": cls.offset_meaning, "normal_offsets": cls.normal_offsets,
                   "parameters": describe(cls)}
            for kind, cls in TRACKS.items()}  # fmt: skip
