"""State feedback on the error states by pole placement (thesis §3.3–3.4).

The error states form four integrator chains, x and y of length 4, z and yaw of length 2
(eqs. 31–35): ė = A′ e + B′ ε. With ε = −K e and K block-diagonal (eq. 43) each chain's gains
are the coefficients of ∏(s − pᵢ): for a chain of length n with ε = −(k₁e₁ + … + kₙeₙ) the
closed-loop characteristic polynomial is sⁿ + kₙ sⁿ⁻¹ + … + k₁. This works for repeated and
complex-conjugate poles alike (``control.place`` refuses repeated poles for a single input).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import scipy.linalg

from ._blas import single_threaded_blas
from .errors import InputError
from .fields import CUSTOM, declare, dump, validate

CHAINS: dict[str, int] = {"x": 4, "y": 4, "z": 2, "yaw": 2}
"""Chain name → length, in the order of the error vector (e₁..e₄, e₅..e₈, e₉..e₁₀, e₁₁..e₁₂)."""

CHAIN_SLICES: dict[str, slice] = {"x": slice(0, 4), "y": slice(4, 8), "z": slice(8, 10), "yaw": slice(10, 12)}

MAX_POLE = 200.0  # rad/s, largest |re| and |im| of a pole
MAX_SETTLE_HORIZON = 1e5  # s: a chain slower than this is reported as never settling (inf)

DEFAULT_POLES: dict[str, tuple[complex, ...]] = {
    "x": (-1.6, -1.8, -2.0, -2.2),
    "y": (-1.6, -1.8, -2.0, -2.2),
    "z": (-1.8, -2.2),
    "yaw": (-2.0, -2.5),
}


def _parse_pole(value: object, where: str) -> complex:
    """A pole is a real number or a pair [re, im]."""
    if isinstance(value, bool):
        raise InputError(where, f"must be a number or [re, im], got {value!r}")
    if isinstance(value, (int, float, complex, np.number)):
        p = complex(value)
    elif isinstance(value, (list, tuple)) and len(value) == 2 and all(
        isinstance(v, (int, float, np.number)) and not isinstance(v, bool) for v in value
    ):
        p = complex(float(value[0]), float(value[1]))
    else:
        raise InputError(where, f"must be a number or [re, im], got {value!r}")
    if not (math.isfinite(p.real) and math.isfinite(p.imag)):
        raise InputError(where, f"must be finite, got {value!r}")
    return p


def _check_chain(name: str, poles: Sequence[complex]) -> tuple[complex, ...]:
    """The chain's poles, or one InputError that lists every problem of the chain (its field is
    the pole's index when there is one problem at one pole)."""
    where = f"controller.poles.{name}"
    n = CHAINS[name]
    problems: list[tuple[str, str]] = []  # (field, message)
    if len(poles) != n:
        problems.append((where, f"needs exactly {n} poles, got {len(poles)}"))
    for i, p in enumerate(poles):
        if p.real >= 0:
            problems.append((f"{where}[{i}]", f"real part must be < 0 (stable), got {_fmt(p)}"))
        elif abs(p.real) > MAX_POLE or abs(p.imag) > MAX_POLE:
            problems.append((f"{where}[{i}]", f"|re| and |im| must be ≤ {MAX_POLE:g} rad/s, got {_fmt(p)}"))
    # complex poles must come with their conjugates (a real polynomial)
    remaining = [p for p in poles if abs(p.imag) > 1e-12]
    while remaining:
        p = remaining.pop(0)
        match = [i for i, q in enumerate(remaining) if abs(q - p.conjugate()) <= 1e-9 * max(1, abs(p))]
        if not match:
            problems.append((where, f"complex pole {_fmt(p)} needs its conjugate {_fmt(p.conjugate())}"))
            continue
        remaining.pop(match[0])
    if len(problems) == 1:
        raise InputError(*problems[0])
    if problems:
        raise InputError(where, "; ".join(m if f == where else f"{f[len(where):]} {m}" for f, m in problems))
    return tuple(complex(p.real, 0.0) if abs(p.imag) <= 1e-12 else p for p in poles)


def _fmt(p: complex) -> str:
    if p.imag == 0:
        return f"{p.real:g}"
    return f"{p.real:g}{p.imag:+g}j"


@dataclass(frozen=True)
class Poles:
    """Closed-loop poles per chain, rad/s: x and y 4 each, z and yaw 2 each."""

    x: tuple[complex, ...] = DEFAULT_POLES["x"]
    y: tuple[complex, ...] = DEFAULT_POLES["y"]
    z: tuple[complex, ...] = DEFAULT_POLES["z"]
    yaw: tuple[complex, ...] = DEFAULT_POLES["yaw"]

    def __post_init__(self) -> None:
        for name in CHAINS:
            object.__setattr__(self, name, _check_chain(name, [complex(p) for p in getattr(self, name)]))

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> Poles:
        if not isinstance(data, Mapping):
            raise InputError("controller.poles", "must be an object {x, y, z, yaw}")
        unknown = set(data) - set(CHAINS)
        if unknown:
            raise InputError(f"controller.poles.{sorted(unknown)[0]}", f"unknown chain; allowed: {list(CHAINS)}")
        chains = {}
        for name in CHAINS:
            raw = data.get(name, DEFAULT_POLES[name])
            if not isinstance(raw, (list, tuple)):
                raise InputError(f"controller.poles.{name}", f"must be a list of {CHAINS[name]} poles")
            chains[name] = tuple(_parse_pole(v, f"controller.poles.{name}[{i}]") for i, v in enumerate(raw))
        return cls(**chains)

    def to_dict(self) -> dict[str, list[float | list[float]]]:
        return {
            name: [p.real if p.imag == 0 else [p.real, p.imag] for p in getattr(self, name)]
            for name in CHAINS
        }

    def all(self) -> np.ndarray:
        """All 12 poles, complex, in chain order."""
        return np.array([p for name in CHAINS for p in getattr(self, name)], dtype=complex)


def chain_gains(poles: Sequence[complex]) -> np.ndarray:
    """Gains [k₁ … kₙ] of one chain so that sⁿ + kₙ sⁿ⁻¹ + … + k₁ = ∏(s − pᵢ)."""
    coeffs = np.real_if_close(np.poly(np.asarray(poles, dtype=complex)), tol=1e6)
    return np.asarray(np.real(coeffs[1:][::-1]), dtype=float)


def chain_matrices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """One integrator chain of length n: A′ (n, n) shift, B′ (n, 1) into the last state."""
    A = np.eye(n, k=1)
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    return A, B


def error_system() -> tuple[np.ndarray, np.ndarray]:
    """ė = A′ e + B′ ε for all 12 error states, A′ (12, 12), B′ (12, 4) (eq. 37)."""
    A = np.zeros((12, 12))
    B = np.zeros((12, 4))
    for col, (name, n) in enumerate(CHAINS.items()):
        a, b = chain_matrices(n)
        sl = CHAIN_SLICES[name]
        A[sl, sl] = a
        B[sl, col : col + 1] = b
    return A, B


def settling_time(A_cl: np.ndarray, *, band: float = 0.02, horizon: float | None = None) -> float:
    """2 % settling time (s) of the chain's first state from e(0) = [1, 0, …, 0]; inf for a
    chain whose slowest mode needs longer than ``MAX_SETTLE_HORIZON``.

    The response is sampled finely on a horizon long enough for the slowest mode; the settling
    time is the last time |e₁| leaves the band, to the sample.
    """
    with single_threaded_blas():
        return _settling_time(A_cl, band, horizon)


def _settling_time(A_cl: np.ndarray, band: float, horizon: float | None) -> float:
    eig = np.linalg.eigvals(A_cl)
    slowest = float(np.min(-eig.real))
    if horizon is None:
        if slowest * MAX_SETTLE_HORIZON < 12.0:  # a mode so slow it settles in no flight
            return math.inf
        horizon = 12.0 / slowest + 5.0
    n_t = 4096
    ts = np.linspace(0.0, horizon, n_t)
    # all powers Φ^k, k < n_t, by doubling: 12 batched products instead of 4096 steps
    powers = np.eye(A_cl.shape[0])[None]
    step = scipy.linalg.expm(A_cl * (ts[1] - ts[0]))
    while len(powers) < n_t:
        powers = np.concatenate([powers, powers @ np.linalg.matrix_power(step, len(powers))])
    e1 = powers[:n_t, 0, 0]  # first state from e(0) = [1, 0, …]
    outside = np.flatnonzero(np.abs(e1) > band)
    return float(ts[outside[-1]]) if outside.size else 0.0


@dataclass(frozen=True)
class ControllerDesign:
    """The block-diagonal state feedback ε = −K e (eq. 43) and what a designer reads off it."""

    poles: Poles
    gains: dict[str, np.ndarray] = field(repr=False)  # chain → (n,) gains
    K: np.ndarray = field(repr=False)  # (4, 12)
    A_cl: np.ndarray = field(repr=False)  # (12, 12), A′ − B′K

    @property
    def gain_vector(self) -> np.ndarray:
        """The 12 gains packed as the kernels take them: [kx1..4, ky1..4, kz1..2, kψ1..2]."""
        return np.concatenate([self.gains[name] for name in CHAINS])

    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A′ − B′K, (12,) complex, sorted by chain as computed."""
        with single_threaded_blas():
            return np.concatenate(
                [np.linalg.eigvals(self.A_cl[CHAIN_SLICES[n], CHAIN_SLICES[n]]) for n in CHAINS]
            )

    @property
    def fastest_rate(self) -> float:
        """The largest pole magnitude, rad/s (it bounds the nonlinear integrator's step)."""
        return float(np.max(np.abs(self.poles.all())))

    def in_cone(self, half_angle_deg: float) -> bool:
        """Whether every pole lies in the left-half-plane cone |Im p| ≤ tan(α)·(−Re p) (Fig. 7);
        α is ``controller.cone_angle``, checked where it is declared."""
        t = math.tan(math.radians(half_angle_deg))
        return bool(all(abs(p.imag) <= t * (-p.real) + 1e-12 for p in self.poles.all()))

    def settling_times(self) -> dict[str, float]:
        """Per chain, the 2 % settling time (s) of its first error state."""
        return {
            name: settling_time(self.A_cl[CHAIN_SLICES[name], CHAIN_SLICES[name]]) for name in CHAINS
        }

    def transition_matrix(self, dt: float) -> np.ndarray:
        """Φ = exp(A_cl dt), (12, 12), block-diagonal: the exact error step of the linear loop."""
        phi = np.zeros((12, 12))
        with single_threaded_blas():
            for name in CHAINS:
                sl = CHAIN_SLICES[name]
                phi[sl, sl] = scipy.linalg.expm(self.A_cl[sl, sl] * dt)
        return phi


def _parse_poles(value: Any, where: str) -> Poles:
    return value if isinstance(value, Poles) else Poles.from_dict(value)


def _poles_schema() -> dict[str, Any]:
    real = {"type": "number", "minimum": -MAX_POLE, "exclusiveMaximum": 0.0}
    pole = {"anyOf": [real, {"type": "array", "prefixItems": [real, {"type": "number", "minimum": -MAX_POLE, "maximum": MAX_POLE}],
                              "minItems": 2, "maxItems": 2, "items": False}],
            "description": "a pole (rad/s): a number, or [re, im] (its conjugate must be in the same chain)"}  # fmt: skip
    return {
        "type": "object",
        "properties": {
            name: {"type": "array", "items": pole, "minItems": n, "maxItems": n, "default": [p.real for p in DEFAULT_POLES[name]],
                   "description": f"{n} closed-loop poles of the {name} chain"}  # fmt: skip
            for name, n in CHAINS.items()
        },
        "additionalProperties": False,
    }


@dataclass(frozen=True)
class ControllerConfig:
    """The controller of a scenario: what the gains are designed from, and the pole cone."""

    poles: Poles = declare(kind=CUSTOM, factory=Poles, unit="rad/s", label="Poles",
                           doc="closed-loop poles per chain; real part < 0, |re|, |im| ≤ 200, complex ones with their conjugates",
                           custom=(_parse_poles, Poles.to_dict, _poles_schema()))  # fmt: skip
    cone_angle: float = declare(45.0, unit="deg", doc="half-angle of the cone the poles should lie in (Fig. 7)", min=0.0, max=90.0,
                                min_exclusive=True, max_exclusive=True, label="Cone half-angle", ui=(5.0, 85.0, 1.0))  # fmt: skip

    CROSS_RULES: ClassVar[tuple[str, ...]] = ("controller.poles: a complex pole needs its conjugate in the same chain",)

    def __post_init__(self) -> None:
        validate(self, "controller.")

    def design(self) -> ControllerDesign:
        """The gains: where a new gain design (LQR, …) enters, selected by a field of this class."""
        return design(self.poles)

    def to_dict(self) -> dict[str, Any]:
        return dump(self)


def design(poles: Poles) -> ControllerDesign:
    """Gains for the requested poles; the closed loop has exactly these eigenvalues."""
    gains = {name: chain_gains(getattr(poles, name)) for name in CHAINS}
    K = np.zeros((4, 12))
    for row, name in enumerate(CHAINS):
        K[row, CHAIN_SLICES[name]] = gains[name]
    A, B = error_system()
    return ControllerDesign(poles=poles, gains=gains, K=K, A_cl=A - B @ K)
