"""State feedback on the error states by pole placement (thesis §3.3–3.4).

The error states form four integrator chains, x and y of length 4, z and yaw of length 2
(eqs. 31–35): ė = A′ e + B′ ε. With ε = −K e and K block-diagonal (eq. 43) each chain's gains
are the coefficients of ∏(s − pᵢ): for a chain of length n with ε = −(k₁e₁ + … + kₙeₙ) the
closed-loop characteristic polynomial is sⁿ + kₙ sⁿ⁻¹ + … + k₁. This works for repeated and
complex-conjugate poles alike (``control.place`` refuses repeated poles for a single input).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import scipy.linalg

from ._blas import single_threaded_blas
from .errors import InputError
from .fields import BOOLEAN, CHOICE, CUSTOM, NESTED, build, declare, dump, json_schema, validate
from .params import QuadParams

CHAINS: dict[str, int] = {"x": 4, "y": 4, "z": 2, "yaw": 2}
"""Chain name → length, in the order of the error vector (e₁..e₄, e₅..e₈, e₉..e₁₀, e₁₁..e₁₂)."""

CHAIN_SLICES: dict[str, slice] = {"x": slice(0, 4), "y": slice(4, 8), "z": slice(8, 10), "yaw": slice(10, 12)}

MAX_POLE = 200.0  # rad/s, largest |re| and |im| of a pole
MIN_POLE = 1e-6  # rad/s, smallest |re| of a pole a design gives (a time constant of 11.6 days: slower than any flight;
# far below it a pole times pole_scale could round to 0: a subnormal −5e-324 × 0.5 did)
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
    if -MIN_POLE < p.real < 0.0:  # (≥ 0: refused as unstable where the chain is checked)
        raise InputError(where, f"real part must be ≤ -{MIN_POLE:g} rad/s (a slower pole's time constant is over 11 days), got {value!r}")
    return p


def _check_chain(name: str, poles: Sequence[complex], *, extra: tuple[int, ...] = (0, 1)) -> tuple[complex, ...]:
    """The chain's poles, or one InputError that lists every problem of the chain (its field is
    the pole's index when there is one problem at one pole). ``extra``: how many poles beyond the
    chain's length are allowed (1: the pole of its integrator, with ``controller.integral``)."""
    where = f"controller.poles.{name}"
    n = CHAINS[name]
    problems: list[tuple[str, str]] = []  # (field, message)
    if len(poles) - n not in extra:
        problems.append((where, _count_message(n, len(poles), extra, "poles", " and its integrator's")))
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


def _count_message(n: int, got: int, extra: tuple[int, ...], noun: str, integrator: str, last: str = "") -> str:
    """"needs exactly …" for a chain of length ``n`` given ``got`` entries, where ``extra`` says how
    many beyond ``n`` are allowed: (0, 1) either, (1,) with integral action, (0,) without."""
    what = {(0, 1): f"{n} {noun} ({n + 1} with controller.integral{last})",
            (1,): f"{n + 1} {noun} with controller.integral true (the chain's {n}{integrator})",
            (0,): f"{n} {noun} (controller.integral is false)"}[extra]  # fmt: skip
    return f"needs exactly {what}, got {got}"


def _chain_lists(data: Any, where: str, defaults: Mapping[str, Sequence[Any]], noun: str, shape: str) -> dict[str, list[Any]]:
    """A JSON object of one list per chain (poles, weights): unknown chains refused by name,
    absent ones at ``defaults``; ``shape`` says what the object must be."""
    if not isinstance(data, Mapping):
        raise InputError(where, f"must be an object {shape}")
    unknown = set(data) - set(CHAINS)
    if unknown:
        raise InputError(f"{where}.{sorted(unknown, key=str)[0]}", f"unknown chain; allowed: {list(CHAINS)}")
    out = {}
    for name in CHAINS:
        raw = data.get(name, defaults[name])
        if not isinstance(raw, (list, tuple)):
            raise InputError(f"{where}.{name}", f"must be a list of {CHAINS[name]} {noun}")
        out[name] = list(raw)
    return out


def _fmt(p: complex) -> str:
    if p.imag == 0:
        return f"{p.real:g}"
    return f"{p.real:g}{p.imag:+g}j"


@dataclass(frozen=True)
class Poles:
    """Closed-loop poles per chain, rad/s: x and y 4 each, z and yaw 2 each (one more each, the
    integrator's, with ``controller.integral``)."""

    x: tuple[complex, ...] = DEFAULT_POLES["x"]
    y: tuple[complex, ...] = DEFAULT_POLES["y"]
    z: tuple[complex, ...] = DEFAULT_POLES["z"]
    yaw: tuple[complex, ...] = DEFAULT_POLES["yaw"]

    def __post_init__(self) -> None:
        for name in CHAINS:
            object.__setattr__(self, name, _check_chain(name, [complex(p) for p in getattr(self, name)]))

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> Poles:
        lists = _chain_lists(data, "controller.poles", DEFAULT_POLES, "poles", "{x, y, z, yaw}")
        return cls(**{name: tuple(_parse_pole(v, f"controller.poles.{name}[{i}]") for i, v in enumerate(raw))
                      for name, raw in lists.items()})  # fmt: skip

    def to_dict(self) -> dict[str, list[float | list[float]]]:
        return {
            name: [p.real if p.imag == 0 else [p.real, p.imag] for p in getattr(self, name)]
            for name in CHAINS
        }

    def all(self) -> np.ndarray:
        """All poles, complex, in chain order."""
        return np.array([p for name in CHAINS for p in getattr(self, name)], dtype=complex)

    def scaled(self, factor: float) -> Poles:
        """Every pole times ``factor`` (the pattern sped up or slowed down); 1 gives these poles."""
        if factor == 1.0:
            return self
        return Poles(**{name: tuple(p * factor for p in getattr(self, name)) for name in CHAINS})


DEFAULT = Poles()
"""The thesis's poles (the default of ``controller.poles``)."""
INTEGRAL_POLE: dict[str, float] = {"x": -1.4, "y": -1.4, "z": -1.4, "yaw": -1.5}
"""The integrator's pole appended to the thesis's poles when ``controller.integral`` is on and no poles are given."""
DEFAULT_INTEGRAL_POLES: dict[str, tuple[complex, ...]] = {name: (*DEFAULT_POLES[name], INTEGRAL_POLE[name]) for name in CHAINS}
DEFAULT_INTEGRAL = Poles(**DEFAULT_INTEGRAL_POLES)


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


INTEGRAL_INDEX: dict[str, int] = {"x": 12, "y": 13, "z": 14, "yaw": 15}
"""Where each chain's integral state ∫e₁ (∫e₅, ∫e₉, ∫e₁₁) sits in the error vector with integral action."""


def chain_index(name: str, integral: bool) -> list[int]:
    """The chain's states in the error vector, in chain order (each the derivative of the one
    before; the last receives the input): [∫e₁, e₁, …, e₄] for x with integral action."""
    sl = CHAIN_SLICES[name]
    return ([INTEGRAL_INDEX[name]] if integral else []) + list(range(sl.start, sl.stop))


def error_system(integral: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """ė = A′ e + B′ ε for all error states (eq. 37): A′ (12, 12), B′ (12, 4); with integral
    action (16, 16) and (16, 4), the states ∫e₁, ∫e₅, ∫e₉, ∫e₁₁ appended (``INTEGRAL_INDEX``)."""
    ne = 16 if integral else 12
    A = np.zeros((ne, ne))
    B = np.zeros((ne, 4))
    for col, name in enumerate(CHAINS):
        idx = chain_index(name, integral)
        a, b = chain_matrices(len(idx))
        A[np.ix_(idx, idx)] = a
        B[idx, col : col + 1] = b
    return A, B


def settling_time(A_cl: np.ndarray, *, band: float = 0.02, horizon: float | None = None, state: int = 0) -> float:
    """2 % settling time (s) of the chain's state ``state`` (its position error e₁: 0, or 1 after
    an integrator) from a unit start of that state; inf for a chain whose slowest mode needs
    longer than ``MAX_SETTLE_HORIZON``.

    The response is sampled finely on a horizon long enough for the slowest mode; the settling
    time is the last time |e₁| leaves the band, to the sample.
    """
    with single_threaded_blas():
        return _settling_time(A_cl, band, horizon, state)


def _settling_time(A_cl: np.ndarray, band: float, horizon: float | None, state: int) -> float:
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
    e1 = powers[:n_t, state, state]  # the state from a unit start of it
    outside = np.flatnonzero(np.abs(e1) > band)
    return float(ts[outside[-1]]) if outside.size else 0.0


@dataclass(frozen=True)
class ControllerDesign:
    """The block-diagonal state feedback ε = −K e (eq. 43) and what a designer reads off it.

    ``gains[chain]`` are in chain order (``chain_index``): with integral action the integrator's
    gain comes first. ``K`` is (4, 12), or (4, 16) with integral action; ``A_cl`` = A′ − B′K.
    """

    poles: Poles  # the closed-loop poles (placed, or those LQR gives)
    gains: dict[str, np.ndarray] = field(repr=False)  # chain → (n,) or (n + 1,) gains, chain order
    K: np.ndarray = field(repr=False)
    A_cl: np.ndarray = field(repr=False)
    integral: bool = False
    method: str = "poles"  # "poles" | "lqr"

    @property
    def gain_vector(self) -> np.ndarray:
        """The 16 gains packed as the kernels take them: [kx1..4, ky1..4, kz1..2, kψ1..2] then the
        integrators' [kx0, ky0, kz0, kψ0] (zeros without integral action)."""
        own = [self.gains[name][1:] if self.integral else self.gains[name] for name in CHAINS]
        integ = [self.gains[name][0] if self.integral else 0.0 for name in CHAINS]
        return np.concatenate([*own, np.array(integ, dtype=float)])

    def index(self, name: str) -> list[int]:
        """The chain's states in the error vector, chain order."""
        return chain_index(name, self.integral)

    def chain_closed_loop(self, name: str) -> np.ndarray:
        """One chain's A′ − B′K, chain order."""
        idx = self.index(name)
        return self.A_cl[np.ix_(idx, idx)]

    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A′ − B′K, complex, sorted by chain as computed."""
        with single_threaded_blas():
            return np.concatenate([np.linalg.eigvals(self.chain_closed_loop(n)) for n in CHAINS])

    @property
    def fastest_rate(self) -> float:
        """The largest pole magnitude, rad/s (it bounds the nonlinear integrator's step)."""
        return float(np.max(np.abs(self.poles.all())))

    def in_cone(self, half_angle_deg: float, chain: str | None = None) -> bool:
        """Whether every pole (of ``chain``, else of all four) lies in the left-half-plane cone
        |Im p| ≤ tan(α)·(−Re p) (Fig. 7); α is ``controller.cone_angle``, checked where it is declared."""
        t = math.tan(math.radians(half_angle_deg))
        poles = self.poles.all() if chain is None else getattr(self.poles, chain)
        return bool(all(abs(p.imag) <= t * (-p.real) + 1e-12 for p in poles))

    def settling_times(self) -> dict[str, float]:
        """Per chain, the 2 % settling time (s) of its position (or yaw) error."""
        return {name: settling_time(self.chain_closed_loop(name), state=1 if self.integral else 0) for name in CHAINS}

    def transition_matrix(self, dt: float) -> np.ndarray:
        """Φ = exp(A_cl dt), (12, 12) or (16, 16), block-diagonal by chain: the exact error step of
        the linear loop."""
        ne = self.A_cl.shape[0]
        phi = np.zeros((ne, ne))
        with single_threaded_blas():
            for name in CHAINS:
                idx = self.index(name)
                phi[np.ix_(idx, idx)] = scipy.linalg.expm(self.chain_closed_loop(name) * dt)
        return phi

    def air_step(self, dt: float, drag_rates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The exact error step of the linear loop with drag: Φ (as :meth:`transition_matrix`) and
        Γ (ne, 3), with the disturbance held over the step, e_{k+1} = Φ e_k + Γ d_k.

        Drag −(D/m)(v − w) on the linear model makes each translational chain's velocity error
        ė₂ = e₃ − (D/m) e₂ + d with d = (D/m)(v_r − w) (v = v_r − e₂): A_cl gains −D/m there, and
        Φ, Γ are the blocks of exp([[A, G], [0, 0]] dt) (G the unit column of that row).
        """
        ne = self.A_cl.shape[0]
        phi = np.zeros((ne, ne))
        gam = np.zeros((ne, 3))
        with single_threaded_blas():
            for c, name in enumerate(CHAINS):
                idx = self.index(name)
                a = self.chain_closed_loop(name).copy()
                m = len(idx)
                big = np.zeros((m + 1, m + 1))
                if c < 3:
                    v = idx.index(CHAIN_SLICES[name].start + 1)  # the velocity error in chain order
                    a[v, v] -= float(drag_rates[c])
                    big[v, m] = 1.0
                big[:m, :m] = a
                step = scipy.linalg.expm(big * dt)
                phi[np.ix_(idx, idx)] = step[:m, :m]
                if c < 3:
                    gam[idx, c] = step[:m, m]
        return phi, gam

    def chain_blocks(self) -> np.ndarray:
        """(4, 5) int64: each chain's error-vector indices in ascending order, −1 padded (the
        linear kernel's propagation blocks)."""
        out = -np.ones((4, 5), dtype=np.int64)
        for row, name in enumerate(CHAINS):
            idx = sorted(self.index(name))
            out[row, : len(idx)] = idx
        return out


def _assemble(gains: dict[str, np.ndarray], integral: bool, poles: Poles, method: str) -> ControllerDesign:
    A, B = error_system(integral)
    K = np.zeros((4, A.shape[0]))
    for row, name in enumerate(CHAINS):
        K[row, chain_index(name, integral)] = gains[name]
    return ControllerDesign(poles=poles, gains=gains, K=K, A_cl=A - B @ K, integral=integral, method=method)


def design(poles: Poles) -> ControllerDesign:
    """Gains for the requested poles; the closed loop has exactly these eigenvalues. Chains with
    one pole more than their length (all of them) get integral action."""
    extra = {len(getattr(poles, name)) - n for name, n in CHAINS.items()}
    if len(extra) != 1:
        raise InputError("controller.poles", "either every chain has one pole more (integral action) or none has")
    gains = {name: chain_gains(getattr(poles, name)) for name in CHAINS}
    return _assemble(gains, extra == {1}, poles, "poles")


# --- LQR ---------------------------------------------------------------------------------------

MAX_WEIGHT = 1e12
MIN_WEIGHT = 1e-9


def _chain_order(weights: Sequence[float], integral: bool) -> list[float]:
    """JSON order (integrator's weight last) → chain order (integrator first)."""
    w = list(weights)
    return w[-1:] + w[:-1] if integral else w


def _json_order(chain: Sequence[float], integral: bool) -> tuple[float, ...]:
    """Chain order → JSON order: the inverse of :func:`_chain_order`."""
    w = list(chain)
    return tuple(w[1:] + w[:1]) if integral else tuple(w)


def _default_q(integral: bool) -> dict[str, tuple[float, ...]]:
    """Q whose LQR poles all have magnitude 2 rad/s (R = 1): for a chain of N integrators
    Q = diag(2^(2N), 2^(2N−2), …, 2^2) in chain order, listed here in the JSON order (the
    integrator's weight last)."""
    out = {}
    for name, n in CHAINS.items():
        N = n + integral
        out[name] = _json_order([2.0 ** (2 * (N - i)) for i in range(N)], integral)
    return out


DEFAULT_Q = _default_q(False)
DEFAULT_Q_INTEGRAL = _default_q(True)


def _check_weights(name: str, values: Sequence[float], integral: bool | None) -> tuple[float, ...]:
    where = f"controller.lqr.q.{name}"
    n = CHAINS[name]
    extra = (0, 1) if integral is None else ((1,) if integral else (0,))
    if len(values) - n not in extra:
        raise InputError(where, _count_message(n, len(values), extra, "weights", ", then its integrator's", last=", the integrator's last"))
    out = []
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not math.isfinite(v):
            raise InputError(f"{where}[{i}]", f"must be a finite number in [{MIN_WEIGHT:g}, {MAX_WEIGHT:g}], got {v!r}")
        if not MIN_WEIGHT <= v <= MAX_WEIGHT:
            raise InputError(f"{where}[{i}]", f"must be in [{MIN_WEIGHT:g}, {MAX_WEIGHT:g}] (a state weight is positive), got {v:g}")
        out.append(float(v))
    return tuple(out)


@dataclass(frozen=True)
class StateWeights:
    """LQR state weights per chain: diagonal Q in the order of the chain's error states
    (x: e₁…e₄ = position, velocity, acceleration, jerk errors), the integrator's weight last."""

    x: tuple[float, ...] = DEFAULT_Q["x"]
    y: tuple[float, ...] = DEFAULT_Q["y"]
    z: tuple[float, ...] = DEFAULT_Q["z"]
    yaw: tuple[float, ...] = DEFAULT_Q["yaw"]

    def __post_init__(self) -> None:
        for name in CHAINS:
            object.__setattr__(self, name, _check_weights(name, list(getattr(self, name)), None))

    @classmethod
    def from_dict(cls, data: Any, where: str = "controller.lqr.q") -> StateWeights:
        if isinstance(data, StateWeights):
            return data
        lists = _chain_lists(data, where, DEFAULT_Q, "positive weights", "{x, y, z, yaw} of weight lists")
        return cls(**{name: _check_weights(name, raw, None) for name, raw in lists.items()})

    def to_dict(self) -> dict[str, list[float]]:
        return {name: list(getattr(self, name)) for name in CHAINS}


DEFAULT_WEIGHTS = StateWeights()
_DEFAULT_INTEGRAL_WEIGHTS = StateWeights(**DEFAULT_Q_INTEGRAL)


def _weights_schema() -> dict[str, Any]:
    w = {"type": "number", "minimum": MIN_WEIGHT, "maximum": MAX_WEIGHT}
    return {
        "type": "object",
        "properties": {
            name: {"type": "array", "items": w, "minItems": n, "maxItems": n + 1, "default": list(DEFAULT_Q[name]),
                   "description": f"{n} weights of the {name} chain's error states "
                                  f"({n + 1} with controller.integral, the integrator's last)"}  # fmt: skip
            for name, n in CHAINS.items()
        },
        "additionalProperties": False,
    }


def _r(name: str) -> Any:
    return declare(1.0, unit="1", doc=f"input weight R of the {name} chain", min=1e-6, max=1e6, label=f"R {name}")


@dataclass(frozen=True)
class InputWeights:
    """LQR input weight R per chain (a positive number: the cost of the chain's input ε)."""

    x: float = _r("x")
    y: float = _r("y")
    z: float = _r("z")
    yaw: float = _r("yaw")

    def __post_init__(self) -> None:
        validate(self, "controller.lqr.r.")

    def to_dict(self) -> dict[str, Any]:
        return dump(self)


def _parse_q(value: Any, where: str) -> StateWeights:
    return StateWeights.from_dict(value, where)


@dataclass(frozen=True)
class LqrWeights:
    """Weights of the linear-quadratic regulator per chain: J = ∫ eᵀQe + R ε² dt."""

    q: StateWeights = declare(kind=CUSTOM, factory=lambda: DEFAULT_WEIGHTS, unit="1", label="Q",
                              doc="diagonal state weights per chain, positive (the integrator's last with controller.integral)",
                              custom=(_parse_q, StateWeights.to_dict, _weights_schema()))  # fmt: skip
    r: InputWeights = declare(kind=NESTED, nested=InputWeights, factory=InputWeights, doc="input weight per chain")

    def __post_init__(self) -> None:
        validate(self, "controller.lqr.")

    def to_dict(self) -> dict[str, Any]:
        return dump(self)

    def scaled(self, factor: float, integral: bool) -> LqrWeights:
        """Weights whose closed-loop poles are these weights' poles times ``factor``: a chain of N
        integrators sped up by s has gains kᵢ sᴺ⁻ⁱ, which LQR gives for Qᵢ s²⁽ᴺ⁻ⁱ⁾ at the same R."""
        if factor == 1.0:
            return self
        q = {}
        for name in CHAINS:
            chain = _chain_order(getattr(self.q, name), integral)
            N = len(chain)
            q[name] = _json_order([w * factor ** (2 * (N - i)) for i, w in enumerate(chain)], integral)
        return LqrWeights(q=_unchecked_weights(q), r=self.r)


def _unchecked_weights(q: dict[str, tuple[float, ...]]) -> StateWeights:
    """Scaled weights may leave the JSON range: they are the design's, not a user's input."""
    w = object.__new__(StateWeights)
    for name in CHAINS:
        object.__setattr__(w, name, q[name])
    return w


def lqr_design(weights: LqrWeights, integral: bool) -> ControllerDesign:
    """Gains from python-control's ``lqr`` on each chain (ė = A′e + B′ε, Q diagonal, R scalar);
    the closed-loop poles are the eigenvalues of A′ − B′K."""
    import control  # 1 s to import: only where an LQR design is asked for

    gains: dict[str, np.ndarray] = {}
    poles: dict[str, tuple[complex, ...]] = {}
    with single_threaded_blas():
        for name, n in CHAINS.items():
            N = n + integral
            A, B = chain_matrices(N)
            Q = np.diag(_chain_order(getattr(weights.q, name), integral))
            R = np.array([[getattr(weights.r, name)]])
            K, _S, E = control.lqr(A, B, Q, R)
            gains[name] = np.asarray(K, dtype=float).reshape(N)
            poles[name] = tuple(_conjugate_exact(np.asarray(E, dtype=complex)))
    for name, ps in poles.items():
        fastest = max(abs(p.real) for p in ps)
        if fastest > MAX_POLE or max(abs(p.imag) for p in ps) > MAX_POLE:
            raise InputError(f"controller.lqr.q.{name}", f"gives a closed-loop pole beyond {MAX_POLE:g} rad/s "
                                                         f"(|re| {fastest:.4g}); lower Q or raise R")  # fmt: skip
    return _assemble(gains, integral, Poles(**poles), "lqr")


def _conjugate_exact(eig: np.ndarray) -> list[complex]:
    """Eigenvalues with tiny imaginary parts set to 0 and complex ones in exact conjugate pairs."""
    out = []
    for p in eig:
        p = complex(p)
        out.append(complex(p.real, 0.0) if abs(p.imag) <= 1e-9 * max(1.0, abs(p)) else p)
    return out


# --- the controller of a scenario ---------------------------------------------------------------

DESIGNS: dict[str, str] = {
    "poles": "gains placing the closed-loop poles given in controller.poles (the thesis's)",
    "lqr": "gains of the linear-quadratic regulator with the weights in controller.lqr (python-control's lqr)",
}
"""The registry of gain designs → meaning."""

FEEDFORWARDS: dict[str, str] = {
    "hover": "the thesis's: from the hover linearisation (exact on the linear model)",
    "flat": "exact for the nonlinear model by differential flatness: thrust, attitude, rates and torques from the "
            "reference's acceleration, jerk and snap (Mellinger & Kumar 2011)",
}  # fmt: skip
"""The registry of feedforward laws → meaning."""


def _parse_poles(value: Any, where: str) -> Poles:
    return value if isinstance(value, Poles) else Poles.from_dict(value)


def _poles_schema() -> dict[str, Any]:
    real = {"type": "number", "minimum": -MAX_POLE, "maximum": -MIN_POLE}
    pole = {"anyOf": [real, {"type": "array", "prefixItems": [real, {"type": "number", "minimum": -MAX_POLE, "maximum": MAX_POLE}],
                              "minItems": 2, "maxItems": 2, "items": False}],
            "description": "a pole (rad/s): a number, or [re, im] (its conjugate must be in the same chain)"}  # fmt: skip
    return {
        "type": "object",
        "properties": {
            name: {"type": "array", "items": pole, "minItems": n, "maxItems": n + 1, "default": [p.real for p in DEFAULT_POLES[name]],
                   "description": f"{n} closed-loop poles of the {name} chain ({n + 1} with controller.integral)"}  # fmt: skip
            for name, n in CHAINS.items()
        },
        "additionalProperties": False,
    }


def _parse_design_params(value: Any, where: str) -> QuadParams | None:
    if value is None or isinstance(value, QuadParams):
        return value
    return build(QuadParams, value, where)


def _dump_design_params(value: QuadParams | None) -> dict[str, Any] | None:
    return None if value is None else value.overrides()


MAX_POLE_SCALE = 100.0
MIN_POLE_SCALE = 1e-3  # (an LQR design scales its weights by pole_scale^(2k): far below, they underflow to 0)


@dataclass(frozen=True)
class ControllerConfig:
    """The controller of a scenario: how the gains are designed, the feedforward, and the pole cone."""

    design: str = declare("poles", kind=CHOICE, choices=tuple(DESIGNS), label="Gain design",
                          doc="; ".join(f"{k}: {v}" for k, v in DESIGNS.items()))  # fmt: skip
    poles: Poles = declare(kind=CUSTOM, factory=lambda: DEFAULT, unit="rad/s", label="Poles",
                           doc="closed-loop poles per chain (design 'poles'); real part in [-200, -1e-06], |im| ≤ 200, "
                               "complex ones with their conjugates",
                           custom=(_parse_poles, Poles.to_dict, _poles_schema()))  # fmt: skip
    lqr: LqrWeights = declare(kind=NESTED, nested=LqrWeights, factory=LqrWeights,
                              doc="LQR weights per chain (design 'lqr'): Q per error state, R per input")  # fmt: skip
    integral: bool = declare(False, kind=BOOLEAN, label="Integral action",
                             doc="each chain also feeds back the integral of its position (yaw) error: one more pole "
                                 "(or Q weight) per chain, and no steady error under a constant disturbance; a chain "
                                 "whose poles (weights) are the defaults gets the integrator's default one appended")  # fmt: skip
    feedforward: str = declare("hover", kind=CHOICE, choices=tuple(FEEDFORWARDS), label="Feedforward",
                               doc="; ".join(f"{k}: {v}" for k, v in FEEDFORWARDS.items()))  # fmt: skip
    pole_scale: float = declare(1.0, unit="1", doc="factor on every closed-loop pole (the LQR weights scaled to match): "
                                "> 1 is a faster, < 1 a slower controller", min=MIN_POLE_SCALE, max=MAX_POLE_SCALE,
                                label="Pole scale", ui=(0.2, 5.0, 0.05))  # fmt: skip
    design_params: QuadParams | None = declare(None, kind=CUSTOM, nullable=True,
                                               doc="the parameters the controller is designed for (its feedforward and mixer); "
                                                   "null: the flown drone's params",
                                               custom=(_parse_design_params, _dump_design_params,
                                                       {"anyOf": [json_schema(QuadParams), {"type": "null"}]}))  # fmt: skip
    cone_angle: float = declare(45.0, unit="deg", doc="half-angle of the cone the poles should lie in (Fig. 7)", min=0.0, max=90.0,
                                min_exclusive=True, max_exclusive=True, label="Cone half-angle", ui=(5.0, 85.0, 1.0))  # fmt: skip

    CROSS_RULES: ClassVar[tuple[str, ...]] = (
        "controller.poles: a complex pole needs its conjugate in the same chain",
        "controller.poles and controller.lqr.q: one more entry per chain exactly when controller.integral is true",
        "controller.pole_scale × the fastest pole ≤ 200 rad/s",
    )

    def __post_init__(self) -> None:
        validate(self, "controller.")
        if self.integral:  # a chain left at its default gets the integrator's default pole (weight) appended
            poles = {name: DEFAULT_INTEGRAL_POLES[name] if getattr(self.poles, name) == DEFAULT_POLES[name]
                     else getattr(self.poles, name) for name in CHAINS}  # fmt: skip
            q = {name: DEFAULT_Q_INTEGRAL[name] if getattr(self.lqr.q, name) == DEFAULT_Q[name]
                 else getattr(self.lqr.q, name) for name in CHAINS}  # fmt: skip
            object.__setattr__(self, "poles", DEFAULT_INTEGRAL if poles == DEFAULT_INTEGRAL_POLES else Poles(**poles))
            object.__setattr__(self, "lqr", LqrWeights(q=StateWeights(**q), r=self.lqr.r))
        if self.design == "poles":
            for name in CHAINS:
                _check_chain(name, getattr(self.poles, name), extra=(1,) if self.integral else (0,))
            fastest = float(np.max(np.abs(self.poles.all())))
            if fastest * self.pole_scale > MAX_POLE:
                raise InputError("controller.pole_scale", f"must be ≤ {MAX_POLE / fastest:.4g}: the fastest pole ({fastest:.4g} "
                                                          f"rad/s) times it must stay ≤ {MAX_POLE:g} rad/s, got {self.pole_scale:g}")  # fmt: skip
        else:
            for name in CHAINS:
                _check_weights(name, getattr(self.lqr.q, name), self.integral)
            try:
                self.designed()
            except InputError as exc:
                if self.pole_scale == 1.0:
                    raise
                size = "large" if self.pole_scale > 1.0 else "small"
                raise InputError("controller.pole_scale", f"too {size} for these weights: {exc.message}") from None

    def designed(self) -> ControllerDesign:
        """The gains: the registry's design (``DESIGNS``) selected by ``design``, sped up by
        ``pole_scale``; where a new gain design enters."""
        return _cached_design(self.design, self.poles, self.lqr, self.integral, self.pole_scale)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form; the LQR weights and the design parameters only where they say something
        (weights in use or changed, parameters given), so that a file stays as short as its design."""
        out = dump(self)
        if self.design != "lqr" and self.lqr.q in (DEFAULT_WEIGHTS, _DEFAULT_INTEGRAL_WEIGHTS) and self.lqr.r == InputWeights():
            del out["lqr"]
        if self.design_params is None:
            del out["design_params"]
        return out


@functools.lru_cache(maxsize=256)
def _cached_design(kind: str, poles: Poles, lqr: LqrWeights, integral: bool, scale: float) -> ControllerDesign:
    if kind == "poles":
        return design(poles.scaled(scale))
    return lqr_design(lqr.scaled(scale, integral), integral)
