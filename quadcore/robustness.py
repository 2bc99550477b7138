"""Robustness of a design: the drone flown differs from the one the controller was designed for.

The controller computes its error states, feedforward and rotor commands from its design
parameters (``controller.design_params``, index n below); the drone flown has its own (index t).
Linearised at hover, each chain of the flown drone under the nominal controller is

    x, y: ė₂ = γ e₃ + …,  ė₄ = β ε     (γ = g_t / g_n; β = (I_n / I_t)(l_t k_t / l_n k_n))
    z:    ė₂ = μ ε + …                 (μ = (m_n / m_t)(k_t / k_n))
    yaw:  ė₂ = β_ψ ε + …               (β_ψ = (Izz_n / Izz_t)(b_t / b_n))

the dots being reference and gravity terms that drive the errors but leave the poles alone.
So the flown closed loop is A_t − B_t K with A_t the chain's shift matrix carrying γ, and
B_t = β B′. With rotor lag (``params.rotor_time_constant`` τ) each chain's input reaches it through
1/(τ s + 1) (the rotor speeds, and so the thrust and torques, follow their commands so at
hover): the chain gains that state, and its poles are the roots of (τ s + 1) sⁿ + kₙ sⁿ⁻¹ + … + k₁.
The loop broken at the chain's input, L(s) = K (sI − A_t)⁻¹ B_t, gives the gain, phase and delay
margins (python-control's ``stability_margins``).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ._blas import single_threaded_blas
from .controller import CHAINS, ControllerDesign, chain_matrices, settling_time
from .params import QuadParams


def chain_factors(params: QuadParams, design_params: QuadParams | None) -> dict[str, tuple[float, float]]:
    """Per chain (γ, β): the flown drone's gain on the chain's acceleration state and on its input,
    relative to the design (both 1 for the same drone)."""
    n, t = design_params or params, params
    gamma = t.g / n.g
    return {
        "x": (gamma, (n.Iyy / t.Iyy) * (t.l * t.k) / (n.l * n.k)),
        "y": (gamma, (n.Ixx / t.Ixx) * (t.l * t.k) / (n.l * n.k)),
        "z": (1.0, (n.m / t.m) * (t.k / n.k)),
        "yaw": (1.0, (n.Izz / t.Izz) * (t.b / n.b)),
    }


def flown_chain(design: ControllerDesign, name: str, params: QuadParams,
                design_params: QuadParams | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """(A_t, B_t, K) of one chain of the flown drone, chain order (the integrator first), with the
    rotors' lag state last where the flown drone has one."""
    gamma, beta = chain_factors(params, design_params)[name]
    N = len(design.index(name))
    A, B = chain_matrices(N)
    if name in ("x", "y"):  # ė₂ = γ e₃: the velocity error's row, the acceleration error's column
        row = 2 if design.integral else 1
        A[row, row + 1] = gamma
    K = design.gains[name].reshape(1, N)
    tau = params.rotor_time_constant
    if tau is None:
        return A, beta * B, K
    # the lagged input ν: ν̇ = (ε − ν)/τ drives the chain's last state as β ν
    Al = np.zeros((N + 1, N + 1))
    Al[:N, :N] = A
    Al[:N, N] = beta * B[:, 0]
    Al[N, N] = -1.0 / tau
    Bl = np.zeros((N + 1, 1))
    Bl[N, 0] = 1.0 / tau
    return Al, Bl, np.hstack([K, np.zeros((1, 1))])


def flown_eigenvalues(design: ControllerDesign, params: QuadParams, design_params: QuadParams | None) -> np.ndarray:
    """Closed-loop poles of the flown drone's hover linearisation under the design's gains,
    complex, by chain (equal to ``design.closed_loop_eigenvalues()`` for the designed drone)."""
    out = []
    with single_threaded_blas():
        for name in CHAINS:
            A, B, K = flown_chain(design, name, params, design_params)
            out.append(np.linalg.eigvals(A - B @ K))
    return np.concatenate(out)


def flown_settling_times(design: ControllerDesign, params: QuadParams, design_params: QuadParams | None) -> dict[str, float]:
    """Per chain, the 2 % settling time (s) of the flown drone's position (or yaw) error under the
    design's gains (``controller.settling_time`` of its flown closed loop; the rotors' lag, where
    it has one, starts at rest); equal to ``design.settling_times()`` for the designed drone."""
    out = {}
    for name in CHAINS:
        A, B, K = flown_chain(design, name, params, design_params)
        out[name] = settling_time(A - B @ K, state=1 if design.integral else 0)
    return out


@dataclass(frozen=True)
class Margins:
    """Stability margins of one chain's loop L(s) = K (sI − A)⁻¹ B broken at its input.

    ``gain_margin``: the factor on the loop gain at the phase crossover (None: no crossover,
    infinite); below 1 it is the factor by which the gain may *drop* (a chain of integrators is
    conditionally stable). ``upper_gain`` and ``lower_gain`` bound the stable factors from every
    crossover, in dB as ``upper_db`` (> 0) and ``lower_db`` (< 0). ``phase_margin`` deg at the gain crossover ``gain_crossover`` rad/s;
    ``delay_margin`` s, the input delay that destabilises the loop (phase margin / crossover).
    """

    gain_margin: float | None
    phase_margin: float | None  # deg
    delay_margin: float | None  # s
    gain_crossover: float | None  # rad/s
    phase_crossover: float | None  # rad/s
    # the interval of loop-gain factors k (k = 1: the design) that keep the loop stable, from every phase
    # crossover: up to ``upper_gain`` (None: any), down to ``lower_gain`` (None: any, down to 0)
    upper_gain: float | None = None
    lower_gain: float | None = None

    @property
    def upper_db(self) -> float | None:
        """The upper gain margin, dB (> 0; None: infinite)."""
        return None if self.upper_gain is None else 20.0 * math.log10(self.upper_gain)

    @property
    def lower_db(self) -> float | None:
        """The lower gain margin, dB (< 0; None: the gain may drop to zero, −∞ dB)."""
        return None if self.lower_gain is None else 20.0 * math.log10(self.lower_gain)

    def to_dict(self) -> dict[str, float | None]:
        return {"gain_margin": self.gain_margin, "phase_margin": self.phase_margin, "delay_margin": self.delay_margin,
                "gain_crossover": self.gain_crossover, "phase_crossover": self.phase_crossover,
                "upper_gain_margin_db": self.upper_db, "lower_gain_margin_db": self.lower_db}  # fmt: skip


MAX_GAIN_FACTOR = 1e6  # a crossover past ±120 dB is numerical (|L| ≈ 0 far above every pole): the margin counts as infinite


def _finite(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def margins(design: ControllerDesign, params: QuadParams, design_params: QuadParams | None = None) -> dict[str, Margins]:
    """Per chain, the margins of the flown drone's loop under the design's gains."""
    import control  # 1 s to import: only where margins are asked for

    out = {}
    with single_threaded_blas(), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # python-control compares NaN where a crossover is absent
        for name in CHAINS:
            A, B, K = flown_chain(design, name, params, design_params)
            loop = control.ss(A, B, K, 0)
            gm, pm, _sm, wpc, wgc, _wms = control.stability_margins(loop)
            every = [float(g) for g in np.atleast_1d(control.stability_margins(loop, returnall=True)[0])
                     if math.isfinite(g) and 1.0 / MAX_GAIN_FACTOR < g < MAX_GAIN_FACTOR]  # fmt: skip
            pm_f, wgc_f = _finite(pm), _finite(wgc)
            delay = None if pm_f is None or not wgc_f else math.radians(pm_f) / wgc_f
            out[name] = Margins(_finite(gm), pm_f, delay, wgc_f, _finite(wpc), upper_gain=min((g for g in every if g > 1.0), default=None),
                                lower_gain=max((g for g in every if g < 1.0), default=None))  # fmt: skip
    return out


__all__ = ["Margins", "chain_factors", "flown_chain", "flown_eigenvalues", "margins"]
