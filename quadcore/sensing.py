"""What the controller measures and how it estimates the state: sensor noise, a sampling rate,
and a Luenberger observer or a steady-state Kalman filter per chain.

``sensing: {noise: {position, velocity, angles, rates}, rate, outputs, estimator: {kind, poles,
process_noise, angular_noise}, seed}``. With ``estimator.kind: "perfect"`` (the default) the
controller knows the true state at every instant, as in the thesis, and the noise is not used.
Otherwise the drone is measured every 1/``rate`` s (a whole number of output samples): with
``outputs: "position"`` the thesis's output map y = (x, y, z, ψ) (eq. 27; the thesis shows the
system observable from it), with ``"full"`` every state; each measurement carries white Gaussian
noise of the given standard deviation (seeded: run r of ``runs`` uses seed + r).

The estimator is continuous–discrete, per chain (x: [x, ẋ, θ, θ̇], y: [y, ẏ, φ, φ̇], z: [z, ż],
yaw: [ψ, ψ̇]): between measurements it predicts with the hover model (the design's parameters and
drag, the commanded input; the wind is unknown to it), at a measurement it corrects
x̂⁺ = x̂⁻ + K (y − C x̂⁻). The controller feeds back x̂ instead of the state. ``observer``: K places
the poles of the estimation error e⁻_{k+1} = Φ (I − K C) e⁻_k at e^{pT} for the requested
continuous poles p (python-control's ``place`` on the dual system (Φᵀ, Cᵀ), then K = Φ⁻¹ L);
``kalman``: the steady-state Kalman gain of python-control's ``dlqe`` for Φ = e^{AT}, the process
noise Q = ∫₀ᵀ e^{Aτ} G W Gᵀ e^{Aᵀτ} dτ of a white acceleration (``process_noise``, m/s²/√Hz, on the
velocities) and angular acceleration (``angular_noise``, rad/s²/√Hz, on the rates), and
R = diag(σ²) of the noise levels; its P is the predicted error covariance.
"""

from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ._blas import single_threaded_blas
from .controller import CHAINS, MAX_POLE, MIN_POLE, _chain_lists, _fmt, _parse_pole
from .errors import InputError
from .fields import CHOICE, CUSTOM, INTEGER, NESTED, build, declare, dump, validate
from .params import QuadParams

KINDS: dict[str, str] = {
    "perfect": "the controller knows the true state at every instant (the thesis's; the noise is not used)",
    "observer": "a Luenberger observer per chain with the poles in sensing.estimator.poles",
    "kalman": "a steady-state Kalman filter per chain from the noise levels and the process noise",
}
OUTPUTS: dict[str, str] = {
    "position": "x, y, z and ψ (the thesis's output map, eq. 27)",
    "full": "every state: positions, velocities, angles and rates",
}
CHAIN_STATES: dict[str, tuple[int, ...]] = {"x": (0, 1, 8, 9), "y": (2, 3, 6, 7), "z": (4, 5), "yaw": (10, 11)}
"""Each chain's states in the model's state vector (``model.STATE_NAMES``), chain order."""
NOISE_OF_STATE = ("position", "velocity", "position", "velocity", "position", "velocity", "angles", "rates", "angles", "rates",
                  "angles", "rates")  # fmt: skip
OBSERVER_SPAN = 10.0
"""An observer's fastest pole |p| × the measurement period at most this: past it e^(pT) nears 0 and pole
placement fails in double precision (seen from 20 on: 2 in 508 random designs; none of 632 at 10)."""
DEFAULT_OBSERVER_POLES: dict[str, tuple[float, ...]] = {"x": (-6.0, -7.0, -8.0, -9.0), "y": (-6.0, -7.0, -8.0, -9.0),
                                                         "z": (-6.0, -8.0), "yaw": (-6.0, -8.0)}  # fmt: skip


@dataclass(frozen=True)
class Noise:
    """Standard deviations of the measurement noise (white, Gaussian)."""

    position: float = declare(0.0, unit="m", doc="of each measured position", min=0.0, max=10.0, label="Position noise σ", ui=(0.0, 0.5, 0.005))
    velocity: float = declare(0.0, unit="m/s", doc="of each measured velocity", min=0.0, max=10.0, label="Velocity noise σ", ui=(0.0, 0.5, 0.005))
    angles: float = declare(0.0, unit="rad", doc="of each measured angle", min=0.0, max=1.0, label="Angle noise σ", ui=(0.0, 0.1, 0.001))
    rates: float = declare(0.0, unit="rad/s", doc="of each measured angular rate", min=0.0, max=10.0, label="Rate noise σ", ui=(0.0, 0.5, 0.005))

    def __post_init__(self) -> None:
        validate(self, "sensing.noise.")

    def to_dict(self) -> dict[str, Any]:
        return dump(self)


def _parse_observer_poles(value: Any, where: str) -> dict[str, tuple[complex, ...]]:
    if isinstance(value, dict) and all(isinstance(v, tuple) for v in value.values()) and set(value) == set(CHAINS):
        return value
    lists = _chain_lists(value, where, DEFAULT_OBSERVER_POLES, "poles", "{x, y, z, yaw}")
    out = {}
    for name, raw in lists.items():
        at = f"{where}.{name}"
        poles = [_parse_pole(v, f"{at}[{i}]") for i, v in enumerate(raw)]
        if len(poles) != CHAINS[name]:
            raise InputError(at, f"needs exactly {CHAINS[name]} poles (one per state of the chain), got {len(poles)}")
        for i, p in enumerate(poles):
            if p.real >= 0 or abs(p.real) > MAX_POLE or abs(p.imag) > MAX_POLE:
                raise InputError(f"{at}[{i}]", f"real part must be in [-{MAX_POLE:g}, -{MIN_POLE:g}] and |im| ≤ {MAX_POLE:g} rad/s, got {_fmt(p)}")
        for i, p in enumerate(poles):
            if any(abs(p - q) <= 1e-9 * max(1.0, abs(p)) for q in poles[:i]):
                raise InputError(f"{at}[{i}]", f"repeats pole {_fmt(p)}: an observer of one output per chain needs distinct poles")
            if abs(p.imag) > 1e-12 and not any(abs(q - p.conjugate()) <= 1e-9 * max(1.0, abs(p)) for q in poles):
                raise InputError(at, f"complex pole {_fmt(p)} needs its conjugate {_fmt(p.conjugate())}")
        out[name] = tuple(poles)
    return out


def _dump_poles(value: dict[str, tuple[complex, ...]]) -> dict[str, list[Any]]:
    return {name: [p.real if p.imag == 0 else [p.real, p.imag] for p in value[name]] for name in CHAINS}


_POLE_ITEM = {"anyOf": [{"type": "number", "maximum": -MIN_POLE, "minimum": -MAX_POLE},
                        {"type": "array", "prefixItems": [{"type": "number", "maximum": -MIN_POLE, "minimum": -MAX_POLE},
                                                          {"type": "number", "minimum": -MAX_POLE, "maximum": MAX_POLE}],
                         "minItems": 2, "maxItems": 2, "items": False}]}  # fmt: skip
POLES_SCHEMA = {"type": "object", "additionalProperties": False,
                "properties": {n: {"type": "array", "items": _POLE_ITEM, "minItems": k, "maxItems": k, "uniqueItems": True}
                               for n, k in CHAINS.items()}}  # fmt: skip


@dataclass(frozen=True)
class Estimator:
    """How the controller estimates the state from the measurements."""

    kind: str = declare("perfect", kind=CHOICE, choices=tuple(KINDS), label="Estimator", doc="; ".join(f"{k}: {v}" for k, v in KINDS.items()))
    poles: dict[str, tuple[complex, ...]] = declare(kind=CUSTOM, factory=lambda: _parse_observer_poles({}, "sensing.estimator.poles"),
                                                    unit="rad/s", doc="the observer's estimation-error poles per chain (continuous time; "
                                                    "distinct, stable; x and y 4 each, z and yaw 2; a complex pole [re, im] with its "
                                                    "conjugate [re, -im], and no two within 1e-9 of each other (relative), which a "
                                                    "schema cannot say)",
                                                    custom=(_parse_observer_poles, _dump_poles, POLES_SCHEMA))  # fmt: skip
    process_noise: float = declare(0.5, unit="m/s^2/sqrt(Hz)", min=1e-6, max=1000.0, label="Process noise", ui=(0.01, 10.0, 0.01),
                                   doc="the Kalman filter's white acceleration noise on the velocities")  # fmt: skip
    angular_noise: float = declare(1.0, unit="rad/s^2/sqrt(Hz)", min=1e-6, max=1e5, label="Angular process noise", ui=(0.01, 20.0, 0.01),
                                   doc="the Kalman filter's white angular acceleration noise on the rates")  # fmt: skip

    def __post_init__(self) -> None:
        validate(self, "sensing.estimator.")

    def to_dict(self) -> dict[str, Any]:
        return dump(self)


@dataclass(frozen=True)
class Sensing:
    """What the controller measures, how often, with what noise, and how it estimates the state."""

    noise: Noise = declare(kind=NESTED, nested=Noise, factory=Noise, doc="measurement noise levels (standard deviations)")
    rate: float | None = declare(None, unit="Hz", nullable=True, min=0.0, max=1000.0, min_exclusive=True, label="Measurement rate",
                                 doc="measurements per second, a whole fraction of sample_rate; null: every sample")  # fmt: skip
    outputs: str = declare("position", kind=CHOICE, choices=tuple(OUTPUTS), label="Measured",
                           doc="; ".join(f"{k}: {v}" for k, v in OUTPUTS.items()))  # fmt: skip
    estimator: Estimator = declare(kind=NESTED, nested=Estimator, factory=Estimator, doc="the state estimator")
    seed: int = declare(0, kind=INTEGER, min=0, max=2**31 - 1, label="Noise seed", doc="seed of the measurement noise (run r: seed + r)")

    CROSS_RULES: ClassVar[tuple[str, ...]] = (
        "sensing.rate must divide sample_rate (a whole number of samples per measurement)",
        "sensing.estimator.kind kalman: every measured output has noise > 0",
        f"sensing.estimator.kind observer: every pole's |p| (rad/s) ≤ {OBSERVER_SPAN:g} × the measurement rate (sensing.rate, "
        "or sample_rate when it is null)",
    )

    def __post_init__(self) -> None:
        validate(self, "sensing.")
        if self.estimator.kind == "kalman":
            for name in self.measured_noise_kinds:
                if getattr(self.noise, name) <= 0.0:
                    raise InputError(f"sensing.noise.{name}", f"must be > 0 for the Kalman filter (it weighs each measurement by "
                                                              f"its noise); outputs '{self.outputs}' measure it")  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        return dump(self)

    @property
    def perfect(self) -> bool:
        return self.estimator.kind == "perfect"

    @property
    def measured_noise_kinds(self) -> tuple[str, ...]:
        return ("position", "angles") if self.outputs == "position" else ("position", "velocity", "angles", "rates")

    def every(self, sample_rate: float) -> int:
        """Output samples per measurement (InputError naming sensing.rate when it does not divide)."""
        if self.rate is None:
            return 1
        ratio = sample_rate / self.rate
        m = round(ratio) if math.isfinite(ratio) else 0
        if m < 1 or abs(ratio - m) > 1e-9 * ratio:
            allowed = ", ".join(f"{sample_rate / k:g}" for k in range(1, 6))
            raise InputError("sensing.rate", f"must divide sample_rate ({sample_rate:g} Hz) into whole samples, got {self.rate:g} Hz; "
                                             f"allowed: {allowed}, … Hz")  # fmt: skip
        return int(m)

    def check_rates(self, sample_rate: float) -> int:
        """``every`` (samples per measurement), and the observer's rule: its fastest pole at most
        OBSERVER_SPAN time constants between two measurements (InputError naming the rate)."""
        every = self.every(sample_rate)
        if self.estimator.kind == "observer":
            fastest = max(abs(complex(p)) for chain in self.estimator.poles.values() for p in chain)
            rate = sample_rate / every
            if fastest > OBSERVER_SPAN * rate:
                field = "sample_rate" if self.rate is None else "sensing.rate"
                raise InputError(field, f"must be at least {fastest / OBSERVER_SPAN:.6g} Hz for the observer's fastest pole "
                                        f"({fastest:g} rad/s), got {rate:g} Hz: at most {OBSERVER_SPAN:g} of its time constants "
                                        "between measurements (slower, its discrete poles e^(pT) cannot be placed in double "
                                        "precision); or choose slower sensing.estimator.poles")  # fmt: skip
        return every


def parse_sensing(value: Any, where: str) -> Sensing:
    return value if isinstance(value, Sensing) else build(Sensing, value, where)


# --- design ---------------------------------------------------------------------------------------

def chain_model(name: str, params: QuadParams) -> tuple[np.ndarray, np.ndarray]:
    """The hover model of one chain with drag, chain order (``CHAIN_STATES``): A (n, n), B (n, 1)."""
    g, drag = params.g, params.drag_rates
    if name in ("x", "y"):
        c = 0 if name == "x" else 1
        A = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, -drag[c], g if name == "x" else -g, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
        B = np.array([[0.0], [0.0], [0.0], [1.0 / (params.Iyy if name == "x" else params.Ixx)]])
    elif name == "z":
        A = np.array([[0.0, 1.0], [0.0, -drag[2]]])
        B = np.array([[0.0], [1.0 / params.m]])
    else:
        A = np.array([[0.0, 1.0], [0.0, 0.0]])
        B = np.array([[0.0], [1.0 / params.Izz]])
    return A, B


@dataclass(frozen=True)
class ChainEstimator:
    """One chain's estimator: output rows C (ny, n), gain K (n, ny) of x̂⁺ = x̂⁻ + K (y − C x̂⁻), the
    step Φ = e^{AT}, the error poles (continuous, log(eig(Φ(I − K C)))/T), the observability rank
    of (A, C), and for the Kalman filter its predicted error covariance P and update (I − K C) P."""

    name: str
    A: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Phi: np.ndarray
    poles: np.ndarray
    observability_rank: int
    P: np.ndarray | None = None
    P_updated: np.ndarray | None = None
    Q: np.ndarray | None = None
    R: np.ndarray | None = None


@dataclass(frozen=True)
class EstimatorDesign:
    """Every chain's estimator for a sensing setup, and what the kernels take."""

    sensing: Sensing
    period: float  # s between measurements
    every: int  # output samples per measurement
    chains: dict[str, ChainEstimator]
    outputs: tuple[int, ...]  # the measured states (model state indices), in output order
    sigmas: np.ndarray  # (ny,) noise standard deviation of each output
    g: float = 9.81  # gravity of the design (the error coordinates' scale of the angles)

    @property
    def gain(self) -> np.ndarray:
        """K (12, ny) in the model's state order: the correction of the whole state from the residuals."""
        K = np.zeros((12, len(self.outputs)))
        for name, ch in self.chains.items():
            rows = CHAIN_STATES[name]
            cols = [self.outputs.index(rows[i]) for i in np.flatnonzero(ch.C.any(axis=0))]
            K[np.ix_(rows, cols)] = ch.K
        return K

    @property
    def observability_rank(self) -> int:
        """The rank of the whole hover model's observability matrix from the measured outputs."""
        return int(sum(ch.observability_rank for ch in self.chains.values()))

    def poles(self) -> dict[str, list[complex]]:
        return {name: [complex(p) for p in ch.poles] for name, ch in self.chains.items()}

    @property
    def C(self) -> np.ndarray:
        """(ny, 12): the measured states."""
        return np.eye(12)[list(self.outputs)]

    def error_jump(self) -> tuple[np.ndarray, np.ndarray]:
        """The measurement's effect on the estimation error in the controller's error coordinates
        (the linear loop's): η = e − ê = M ε (ε = x̂ − x), so ε⁺ = (I − K C) ε⁻ + K v becomes
        η⁺ = J η⁻ + (M K) v with J = M (I − K C) M⁻¹. Returns (J (12, 12), M K (12, ny))."""
        M = error_map(self.g)
        K = self.gain
        with single_threaded_blas():
            J = M @ (np.eye(12) - K @ self.C) @ np.linalg.inv(M)
            return np.ascontiguousarray(J), np.ascontiguousarray(M @ K)


def _van_loan(A: np.ndarray, GW: np.ndarray, T: float) -> np.ndarray:
    """∫₀ᵀ e^{Aτ} GW e^{Aᵀτ} dτ (Van Loan 1978)."""
    import scipy.linalg

    n = A.shape[0]
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = -A
    big[:n, n:] = GW
    big[n:, n:] = A.T
    F = scipy.linalg.expm(big * T)
    return F[n:, n:].T @ F[:n, n:]


def design_estimator(sensing: Sensing, params: QuadParams, sample_rate: float) -> EstimatorDesign | None:
    """The estimator of ``sensing`` for the drone of ``params`` (the controller's design
    parameters), measuring every ``every`` samples; None for ``perfect``. Designed once per
    setup (the designer re-flies a design many times)."""
    if sensing.perfect:
        return None
    key = (json.dumps(sensing.to_dict(), sort_keys=True), params, float(sample_rate))
    with _LOCK:
        hit = _DESIGNS.get(key)
    if hit is None:
        hit = _design(sensing, params, sample_rate)
        with _LOCK:
            if len(_DESIGNS) >= 64:
                _DESIGNS.pop(next(iter(_DESIGNS)))
            _DESIGNS[key] = hit
    return hit


_DESIGNS: dict[tuple[str, QuadParams, float], EstimatorDesign] = {}
_LOCK = threading.Lock()


def _observability(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """[C; C A; …; C Aⁿ⁻¹], as python-control's ``obsv`` builds it."""
    n, p = A.shape[0], C.shape[0]
    O = np.zeros((n * p, n))
    O[:p] = C
    for k in range(1, n):
        O[k * p : (k + 1) * p] = O[(k - 1) * p : k * p] @ A
    return O


def _dlqe(Phi: np.ndarray, C: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The steady Kalman predictor of x' = Φ x + w, y = C x + v (E{ww'} = Q, E{vv'} = R): its gain
    L = Φ P Cᵀ (C P Cᵀ + R)⁻¹ and P, the prior covariance, solving the discrete Riccati equation.
    The very operations of python-control's ``dlqe`` (0.10.2, its scipy method: the same bits),
    without importing python-control (1.3 s of a Kalman filter's first flight)."""
    import scipy.linalg

    A, B, QN, RN = np.array(Phi.T, ndmin=2), np.array(C.T, ndmin=2), np.array(Q, ndmin=2), np.array(R, ndmin=2)
    P = scipy.linalg.solve_discrete_are(A, B, QN, RN)
    G = scipy.linalg.solve(B.T @ P @ B + RN, B.T @ P @ A)
    return G.T, P


def _design(sensing: Sensing, params: QuadParams, sample_rate: float) -> EstimatorDesign:
    import scipy.linalg

    every = sensing.check_rates(sample_rate)
    T = every / sample_rate
    full = sensing.outputs == "full"
    outputs: list[int] = []
    chains = {}
    est = sensing.estimator
    with single_threaded_blas():
        for name in CHAINS:
            A, _B = chain_model(name, params)
            n = A.shape[0]
            states = CHAIN_STATES[name]
            measured = list(range(n)) if full else [0]
            C = np.eye(n)[measured]
            outputs += [states[i] for i in measured]
            Phi = scipy.linalg.expm(A * T)
            rank = int(np.linalg.matrix_rank(_observability(A, C)))
            P = Pu = Q = R = None
            if est.kind == "observer":
                import control

                z = np.exp(np.array(est.poles[name]) * T)
                try:
                    Lp = np.asarray(control.place(Phi.T, C.T, z)).T
                except Exception as exc:  # noqa: BLE001 - python-control / scipy raise ValueError or their own
                    raise InputError(f"sensing.estimator.poles.{name}", f"cannot be placed: {exc}") from None
            else:
                G = np.zeros((n, 2 if n == 4 else 1))
                if name == "yaw":
                    G[1, 0] = est.angular_noise
                else:
                    G[1, 0] = est.process_noise
                    if n == 4:
                        G[3, 1] = est.angular_noise
                Q = _van_loan(A, G @ G.T, T)
                Q = 0.5 * (Q + Q.T)
                R = np.diag([getattr(sensing.noise, NOISE_OF_STATE[states[i]]) ** 2 for i in measured])
                Lp, P = _dlqe(Phi, C, Q, R)
            K = np.linalg.solve(Phi, Lp)  # the measurement update's gain: L = Φ K (the predictor's)
            if P is not None:
                Pu = (np.eye(n) - K @ C) @ P
            zeta = np.linalg.eigvals(Phi @ (np.eye(n) - K @ C))
            chains[name] = ChainEstimator(name, A, C, K, Phi, np.log(zeta.astype(complex)) / T, rank, P, Pu, Q, R)
    sigmas = np.array([getattr(sensing.noise, NOISE_OF_STATE[i]) for i in outputs])
    return EstimatorDesign(sensing, T, every, chains, tuple(outputs), sigmas, params.g)


ERROR_OF_STATE = {0: (0, 1.0), 1: (1, 1.0), 8: (2, 1.0), 9: (3, 1.0), 2: (4, 1.0), 3: (5, 1.0), 6: (6, -1.0), 7: (7, -1.0),
                  4: (8, 1.0), 5: (9, 1.0), 10: (10, 1.0), 11: (11, 1.0)}  # fmt: skip
"""Model state → (error-vector index, sign), with the angles scaled by g (eqs. 31–34: e₃ = ẍ_r − gθ, e₇ = ÿ_r + gφ, …)."""


def error_map(g: float) -> np.ndarray:
    """M (12, 12): an estimation error ε = x̂ − x of the state as the error e − ê it makes in the
    controller's error coordinates (thesis eqs. 31–34)."""
    M = np.zeros((12, 12))
    for state, (row, sign) in ERROR_OF_STATE.items():
        M[row, state] = sign * (g if state in (6, 7, 8, 9) else 1.0)
    return M


def augmented_step(design: Any, estimator: EstimatorDesign, params: QuadParams, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The linear loop's exact step with an estimator: the controller's errors e (12, or 16 with
    integral action) and the estimation error η = e − ê (12) together, chain by chain.

    ė = A_cl e + B K_e η (+ ż = e₁ − η₁ with integral action) + G d,  η̇ = M A M⁻¹ η − M G (D/m) w,
    with A the estimator's (= the flown) hover model with drag, d = (D/m)(v_r − w) the drag's
    disturbance and w the wind, both held over the step. Returns Φ (ne + 12)², Γ (ne + 12, 6)
    (columns: d of x, y, z, then w of x, y, z) and the chain blocks (4, 10), −1 padded.
    """
    import scipy.linalg

    from .controller import CHAIN_SLICES

    ne = design.A_cl.shape[0]
    size = ne + 12
    phi = np.zeros((size, size))
    gam = np.zeros((size, 6))
    blocks = -np.ones((4, 10), dtype=np.int64)
    M = error_map(params.g)
    rates = params.drag_rates
    with single_threaded_blas():
        for c, name in enumerate(CHAINS):
            ctl = design.index(name)  # chain order: [∫e₁], e₁ … e_n
            err = list(range(CHAIN_SLICES[name].start, CHAIN_SLICES[name].stop))
            eta = [ne + i for i in err]
            m, k = len(ctl), len(err)
            A = np.zeros((m + k + 2, m + k + 2))
            A[:m, :m] = design.chain_closed_loop(name)
            gains = design.gains[name][1:] if design.integral else design.gains[name]
            A[m - 1, m:m + k] = gains  # ε = −K[z; ê] = −K[z; e] + K_e η
            if design.integral:
                A[0, m] = -1.0  # ż = ê₁ = e₁ − η₁
            states = CHAIN_STATES[name]
            Am, _B = chain_model(name, params)
            Mc = M[np.ix_(err, states)]
            A[m:m + k, m:m + k] = Mc @ Am @ np.linalg.inv(Mc)
            if c < 3:
                v = ctl.index(CHAIN_SLICES[name].start + 1)
                A[v, v] -= rates[c]
                A[v, m + k] = 1.0  # d
                A[m + 1, m + k + 1] = -rates[c]  # the wind on η's velocity (M is 1 there)
            F = scipy.linalg.expm(A * dt)
            rows = ctl + eta
            phi[np.ix_(rows, rows)] = F[: m + k, : m + k]
            if c < 3:
                gam[rows, c] = F[: m + k, m + k]
                gam[rows, 3 + c] = F[: m + k, m + k + 1]
            blocks[c, : m + k] = sorted(rows)
    return phi, gam, blocks



def measurement_noise(design: EstimatorDesign, n_measurements: int, n: int, seed: int) -> np.ndarray:
    """(n_measurements, n, ny): each measurement's noise per drone and output (seeded)."""
    v = np.random.default_rng(seed).standard_normal((n_measurements, n, len(design.outputs)))
    v *= design.sigmas
    return v


__all__ = ["Noise", "Estimator", "Sensing", "EstimatorDesign", "ChainEstimator", "design_estimator", "measurement_noise",
           "chain_model", "KINDS", "OUTPUTS", "CHAIN_STATES"]  # fmt: skip
