"""The air the drones fly in: a mean wind and Dryden turbulence, as the wind each drone meets.

``environment: {wind: [w_x, w_y, w_z] (m/s), turbulence: {intensity, length_scale, seed}}``;
the force is the drag F = −D (v − w) of ``params.drag`` (the simulators add it; without drag
the wind exerts no force, as in the thesis's model).

**Turbulence** follows the Dryden model of MIL-F-8785C: three components, longitudinal u
(along the mean wind), lateral v (horizontal, across it) and vertical w, with the one-sided
spectra (rad/s, V the speed that carries the field past the drone, here the mean wind's)

    Φ_u(ω) = σ_u² (2 L_u / πV) / (1 + (L_u ω / V)²)
    Φ_v(ω) = σ_v² (L_v / πV) (1 + 3 (L_v ω / V)²) / (1 + (L_v ω / V)²)²    (w alike)

and the covariances along the wind R_u(ξ) = σ² e^{−|ξ|/L}, R_v(ξ) = σ² e^{−|ξ|/L} (1 − |ξ|/2L).
Given ``intensity`` σ and ``length_scale`` L, every component has them (isotropic); left null
they follow the low-altitude form from the flight's mean height h and the wind speed W
(taken as W₂₀, the wind at 20 ft): σ_w = 0.1 W, σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4,
L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2, h in ft clamped to [10, 1000] ft.

**One frozen field** (Taylor's hypothesis): the gusts are a field g(ξ) of the along-wind
coordinate, carried by the mean wind, so a drone at p meets g(ê·p − V t), ê the wind's
direction. Drones one behind the other meet the same gust a little later; drones side by side
meet the same gust at once (the field is taken as fully correlated across the wind, which for
the length scales of the model, L ≥ 3 m near the ground and tens of metres above it, is close for
formations a few metres wide: across a distance d the Dryden correlation is about e^{−d/L}).
A drone meets the field at its *reference* position (an exogenous input, the same for both
models; the tracking error is small next to L). The field is generated exactly: each component
is the output of its Dryden shaping filter, a linear system driven by white noise, sampled on
a grid of ξ by its exact discretisation (the stationary covariance P, Φ = e^{A Δξ},
Q = P − Φ P Φᵀ), started in stationarity; so its samples have exactly the Dryden covariance.
The grid step is what the mean wind carries in one output sample, V / sample_rate; between
grid points the wind is interpolated linearly. Seeded (numpy's PCG64): the same seed gives the
same gusts; run r of ``runs`` uses seed + r.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import numpy as np

from ._blas import single_threaded_blas
from .errors import InputError
from .fields import BOOLEAN, CUSTOM, INTEGER, Spec, declare, defaults, dump, optional, validate, vector

WIND_SPEED = Spec(kind="number", doc="mean wind component", unit="m/s", min=-30.0, max=30.0)
MIN_CARRY = 0.1  # m/s: the least mean wind that carries a frozen turbulence field
FT = 0.3048  # m
MAX_GRID = 4_000_000  # field samples per component; a longer field is generated on a coarser grid
COMPONENTS = ("u", "v", "w")


@dataclass(frozen=True)
class Turbulence:
    """Dryden turbulence: a seeded frozen field carried by the mean wind."""

    intensity: float | None = declare(None, unit="m/s", nullable=True, min=0.0, max=20.0, label="Turbulence σ", ui=(0.05, 5.0, 0.05),
                                      doc="rms gust speed σ of every component; null: the low-altitude form (σ_w = 0.1 |wind|)")  # fmt: skip
    length_scale: float | None = declare(None, unit="m", nullable=True, min=0.5, max=2000.0, label="Turbulence scale L", ui=(1.0, 500.0, 1.0),
                                         doc="Dryden length scale L of every component; null: the low-altitude form from the height")  # fmt: skip
    seed: int = declare(0, kind=INTEGER, min=0, max=2**31 - 1, label="Seed", doc="seed of the gusts: the same seed, the same flight")

    def __post_init__(self) -> None:
        validate(self, "environment.turbulence.")

    def to_dict(self) -> dict[str, Any]:
        return dump(self)

    def scales(self, wind_speed: float, height: float) -> tuple[np.ndarray, np.ndarray]:
        """(σ_u, σ_v, σ_w) m/s and (L_u, L_v, L_w) m: as given, or MIL-F-8785C's low-altitude form
        at ``height`` m with W₂₀ = ``wind_speed`` m/s."""
        h = min(max(height / FT, 10.0), 1000.0)  # ft
        base = 0.177 + 0.000823 * h
        if self.intensity is None:
            sw = 0.1 * wind_speed
            sigma = np.array([sw / base**0.4, sw / base**0.4, sw])
        else:
            sigma = np.full(3, self.intensity)
        if self.length_scale is None:
            lu = h / base**1.2 * FT
            length = np.array([lu, lu, h * FT])
        else:
            length = np.full(3, self.length_scale)
        return sigma, length


@dataclass(frozen=True)
class Environment:
    """The air: a mean wind and, optionally, turbulence (they act through ``params.drag``); the
    drones' own air: each one's downwash on the drones below it (``downwash``) and the ground's
    effect on the rotors' thrust (``ground_effect``)."""

    wind: tuple[float, float, float] = declare((0.0, 0.0, 0.0), kind=CUSTOM, unit="m/s", custom=vector(WIND_SPEED),
                                               doc="mean wind [w_x, w_y, w_z], world frame (the velocity of the air)")  # fmt: skip
    turbulence: Turbulence | None = declare(None, kind=CUSTOM, nullable=True, custom=optional(Turbulence),
                                            doc="Dryden gusts carried by the mean wind (null: none)")

    downwash: bool = declare(False, kind=BOOLEAN, label="Downwash",
                             doc="each drone's wake pushes down the drones below it (momentum theory at its rotors, a turbulent "
                                 "round jet below: quadcore.downwash); it acts through params.drag")  # fmt: skip
    ground_effect: bool = declare(False, kind=BOOLEAN, label="Ground effect",
                                  doc="the ground raises a rotor's thrust near it: T / (1 − (R/4z)²) (Cheeseman and Bennett 1955; "
                                      "R params.rotor_radius, z taken no lower than R/2)")  # fmt: skip
    air_density: float = declare(1.225, unit="kg/m^3", min=0.5, max=1.5, label="Air density", ui=(0.9, 1.3, 0.005),
                                 doc="the air's density ρ (the induced speed of the rotors' downwash, sqrt(T / 2ρA)); "
                                     "1.225 at sea level, 15 °C")  # fmt: skip

    CROSS_RULES: ClassVar[tuple[str, ...]] = (f"environment.turbulence needs a mean wind of at least {MIN_CARRY} m/s to carry it",)

    def __post_init__(self) -> None:
        validate(self, "environment.")
        if self.turbulence is not None and self.speed < MIN_CARRY:
            raise InputError("environment.turbulence", f"needs a mean wind of at least {MIN_CARRY} m/s to carry the frozen Dryden "
                                                       f"field (Taylor's hypothesis); environment.wind has {self.speed:g} m/s")  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        """The JSON form; the drones' own air only where it is switched on (a file keeps its form)."""
        out = dump(self)
        for name in ("downwash", "ground_effect", "air_density"):
            if out[name] == defaults(Environment)[name]:
                del out[name]
        return out

    @property
    def speed(self) -> float:
        return float(np.linalg.norm(self.wind))

    @property
    def calm(self) -> bool:
        """No wind and no turbulence: the thesis's still air."""
        return self.speed == 0.0 and self.turbulence is None

    def axes(self) -> np.ndarray:
        """(3, 3): rows ê_u (along the mean wind), ê_v (horizontal, across it), ê_w (up for a horizontal wind)."""
        eu = np.asarray(self.wind, dtype=float) / self.speed
        side = np.cross([0.0, 0.0, 1.0], eu)
        if np.linalg.norm(side) < 1e-9:  # a vertical wind: any horizontal lateral axis
            side = np.array([0.0, 1.0, 0.0])
        ev = side / np.linalg.norm(side)
        return np.array([eu, ev, np.cross(eu, ev)])


def dryden_psd(component: str, omega: np.ndarray, sigma: float, length: float, speed: float) -> np.ndarray:
    """The one-sided Dryden spectrum (m²/s² per rad/s) of component u, v or w at ω rad/s."""
    x = length * np.asarray(omega, dtype=float) / speed
    if component == "u":
        return sigma**2 * 2.0 * length / (math.pi * speed) / (1.0 + x * x)
    return sigma**2 * length / (math.pi * speed) * (1.0 + 3.0 * x * x) / (1.0 + x * x) ** 2


def _shaping(component: str, length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of the shaping filter in the along-wind coordinate ξ, unit-variance output:
    u: 1/(1 + L s), v and w: √(1/2)·… so that the output's covariance is the Dryden one."""
    if component == "u":  # dx/dξ = −x/L + √(2/L) η: variance 1, correlation e^{−ξ/L}
        return np.array([[-1.0 / length]]), np.array([[math.sqrt(2.0 / length)]]), np.array([[1.0]])
    # G(s) = √L (1 + √3 L s) / (1 + L s)² (variance 1), in controllable form
    A = np.array([[0.0, 1.0], [-1.0 / length**2, -2.0 / length]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, math.sqrt(3.0) * length]]) * math.sqrt(length) / length**2
    return A, B, C


class _Filter(NamedTuple):
    """A Dryden component's shaping filter discretised on a grid: what its series of any seed needs."""

    A: np.ndarray
    C: np.ndarray
    Ad: np.ndarray
    Qh: np.ndarray  # Q = Qh Qhᵀ, the covariance of the discrete noise
    P0: np.ndarray  # P = P0 P0ᵀ, the stationary covariance the filter starts in


@functools.lru_cache(maxsize=64)
def _discretised(component: str, length: float, step: float) -> _Filter:
    """The shaping filter's exact discretisation with ``step`` (the same for every seed: a scenario's
    runs compute it once; its Lyapunov, exponential and eigen solves were half of making a field)."""
    import scipy.linalg

    A, B, C = _shaping(component, length)
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)  # the stationary state covariance
    Ad = scipy.linalg.expm(A * step)
    Q = P - Ad @ P @ Ad.T  # exact: x_{k+1} = Ad x_k + w_k keeps the covariance P
    vals, vecs = np.linalg.eigh(0.5 * (Q + Q.T))
    Qh = vecs * np.sqrt(np.clip(vals, 0.0, None))  # (Q may be numerically singular)
    vals0, vecs0 = np.linalg.eigh(P)
    arrays = (A, C, Ad, Qh, vecs0 * np.sqrt(np.clip(vals0, 0.0, None)))
    for a in arrays:
        a.setflags(write=False)  # shared by every call
    return _Filter(*arrays)


def component_series(component: str, sigma: float, length: float, step: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """n samples, ``step`` m apart along the wind, of one Dryden component with rms ``sigma``:
    the shaping filter's exact discretisation, started in its stationary distribution."""
    import scipy.signal

    A, C, Ad, Qh, P0 = _discretised(component, length, step)
    m = A.shape[0]
    x0 = P0 @ rng.standard_normal(m)
    noise = Qh @ rng.standard_normal((m, n))  # w_0 … w_{n−1} (the last one is not needed)
    # y_k = C Ad^k x0 + Σ_{i<k} C Ad^{k−1−i} w_i: the sum is C adj(zI − Ad) w / det(zI − Ad),
    # rational filters with one sample of delay (scipy's lfilter, at C speed)
    if m == 1:
        a = float(Ad[0, 0])
        y = scipy.signal.lfilter([0.0, C[0, 0]], [1.0, -a], noise[0])
    else:
        a11, a12, a21, a22 = Ad[0, 0], Ad[0, 1], Ad[1, 0], Ad[1, 1]
        den = [1.0, -(a11 + a22), a11 * a22 - a12 * a21]
        c0, c1 = C[0, 0], C[0, 1]
        y = (scipy.signal.lfilter([0.0, c0, c1 * a21 - c0 * a22], den, noise[0])
             + scipy.signal.lfilter([0.0, c1, c0 * a12 - c1 * a11], den, noise[1]))  # fmt: skip
    # the start's response C Ad^k x0, Ad^k = e^{A kΔ} = e^{−kΔ/L} (I + N kΔ) with N = A + I/L
    # nilpotent (u: N = 0; v, w: a double pole at −1/L)
    xi = step * np.arange(n)
    N = A + np.eye(m) / length
    decay = np.exp(-xi / length)
    free = decay * (C @ x0)[0] + decay * xi * (C @ N @ x0)[0]
    return sigma * (y + free)


def field(env: Environment, height: float, start: float, n: int, step: float, seed: int) -> np.ndarray:
    """(n, 3): the gust components (u, v, w) on the along-wind grid ξ = start + i·step."""
    assert env.turbulence is not None
    sigma, length = env.turbulence.scales(env.speed, height)
    rng = np.random.default_rng(seed)
    return np.stack([component_series(c, float(sigma[i]), float(length[i]), step, n, rng) for i, c in enumerate(COMPONENTS)], axis=1)


class Airflow:
    """The wind the drones meet at their (reference) ``positions`` (n_t, n, 3) on the sample grid:
    the along-wind coordinate ξ = ê·p − V t and its place on the field's grid are computed once;
    each seed's field is then one gather (the runs of a scenario differ only in their seeds)."""

    def __init__(self, env: Environment, positions: np.ndarray, sample_rate: float) -> None:
        self.env = env
        self.shape = positions.shape
        self.mean = np.asarray(env.wind, dtype=float)
        if env.turbulence is None:
            return
        self.axes = env.axes()
        n_t = positions.shape[0]
        t = np.arange(n_t) / sample_rate
        with single_threaded_blas():
            xi = positions @ self.axes[0] - env.speed * t[:, None]  # (n_t, n)
        lo, hi = float(xi.min()), float(xi.max())
        step = env.speed / sample_rate
        if (hi - lo) / step + 2 > MAX_GRID:
            step = (hi - lo) / (MAX_GRID - 2)
        self.m = int(math.ceil((hi - lo) / step)) + 2
        x = (xi - lo) / step
        self.index = np.minimum(x.astype(np.int64), self.m - 2)
        self.frac = (x - self.index)[..., None]
        self.lo, self.step = lo, step
        self.height = float(np.mean(positions[..., 2]))

    def sample(self, seed_offset: int = 0, out: np.ndarray | None = None) -> np.ndarray:
        """(n_t, n, 3) m/s: the mean wind plus the gusts of the field with seed + ``seed_offset``
        (written into ``out``, e.g. a run's slice of a chunk's array, when given)."""
        out = np.empty(self.shape) if out is None else out
        if self.env.turbulence is None:
            out[...] = self.mean
            return out
        with single_threaded_blas():
            g = field(self.env, self.height, self.lo, self.m, self.step, self.env.turbulence.seed + seed_offset) @ self.axes  # (m, 3) world frame
        slope = np.diff(g, axis=0)  # linear between the grid's points
        g += self.mean
        np.multiply(np.take(slope, self.index, axis=0), self.frac, out=out)
        out += np.take(g, self.index, axis=0)
        return out


def wind_at(env: Environment, positions: np.ndarray, sample_rate: float, seed_offset: int = 0) -> np.ndarray:
    """(n_t, n, 3) m/s: the wind each drone meets at its (reference) ``positions`` (n_t, n, 3) on
    the sample grid: the mean wind plus the frozen field at ξ = ê·p − V t (:class:`Airflow`)."""
    return Airflow(env, positions, sample_rate).sample(seed_offset)


__all__ = ["Environment", "Turbulence", "Airflow", "dryden_psd", "component_series", "field", "wind_at", "COMPONENTS"]
