"""The quadcopter model: nonlinear Newton–Euler dynamics and its hover linearisation.

State (thesis eq. 16), shape (12,): ``[x, ẋ, y, ẏ, z, ż, φ, φ̇, θ, θ̇, ψ, ψ̇]`` (m, m/s, rad,
rad/s), world frame z up. Input (eq. 17), shape (4,): ``u = [T − m g, τφ, τθ, τψ]`` (N, N·m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import layout
from ._blas import single_threaded_blas
from .params import QuadParams

STATE_NAMES = ("x", "vx", "y", "vy", "z", "vz", "phi", "dphi", "theta", "dtheta", "psi", "dpsi")
STATE_UNITS = ("m", "m/s", "m", "m/s", "m", "m/s", "rad", "rad/s", "rad", "rad/s", "rad", "rad/s")
INPUT_NAMES = ("T_minus_mg", "tau_phi", "tau_theta", "tau_psi")
OUTPUT_NAMES = ("x", "y", "z", "psi")


def state_derivative(state: np.ndarray, omega_sq: np.ndarray, params: QuadParams) -> np.ndarray:
    """Nonlinear model ẋ = f(x, ω²) of one drone (eqs. 11–15): the engine's rigid body
    (``engine.physics.rigid_body``) on a block of one.

    Parameters
    ----------
    state : (12,) state, units as in ``STATE_UNITS``.
    omega_sq : (4,) squared rotor speeds, rad²/s², used as given (no clipping).
    """
    from .engine import physics

    L = layout.LANES
    S = np.zeros(layout.N_STATE * L)
    S[: 12 * L : L] = np.asarray(state, dtype=np.float64)
    wk = physics.work()
    wk[layout.W_W * L : (layout.W_W + 4) * L : L] = np.asarray(omega_sq, dtype=np.float64)
    D = np.zeros(layout.N_STATE * L)
    physics.rigid_body(1, S, layout.pack_params(params), wk, D)
    return D[: 12 * L : L].copy()


def input_derivative(state: np.ndarray, u: np.ndarray, params: QuadParams) -> np.ndarray:
    """Nonlinear model in terms of the thesis input u = [T − m g, τφ, τθ, τψ] (no saturation)."""
    omega_sq = rotor_speeds_squared(u, params)
    return state_derivative(state, omega_sq, params)


def rotor_speeds_squared(u: np.ndarray, params: QuadParams) -> np.ndarray:
    """ω² (rad²/s²) that realises input ``u`` (..., 4) through the inverse mixer."""
    u = np.asarray(u, dtype=np.float64)
    wrench = u.copy()
    wrench[..., 0] = wrench[..., 0] + params.m * params.g
    return wrench @ params.mixer_inverse().T


@dataclass(frozen=True)
class LinearModel:
    """ẋ = A x + B u, y = C x at hover (thesis eqs. 25–28). A (12, 12), B (12, 4), C (4, 12)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    @property
    def controllability_rank(self) -> int:
        import control  # 1 s to import (scipy.signal, matplotlib): only where a rank is asked for

        with single_threaded_blas():
            return int(np.linalg.matrix_rank(control.ctrb(self.A, self.B)))

    @property
    def observability_rank(self) -> int:
        import control

        with single_threaded_blas():
            return int(np.linalg.matrix_rank(control.obsv(self.A, self.C)))


def hover_linearization(params: QuadParams) -> LinearModel:
    """Analytic linearisation at hover: ẍ = gθ, ÿ = −gφ, z̈ = u₁/m, φ̈ = u₂/Ixx, θ̈ = u₃/Iyy,
    ψ̈ = u₄/Izz, with outputs y = [x, y, z, ψ] (eq. 27)."""
    A = np.zeros((12, 12))
    for i in range(0, 12, 2):
        A[i, i + 1] = 1.0
    A[1, 8] = params.g
    A[3, 6] = -params.g
    B = np.zeros((12, 4))
    B[5, 0] = 1.0 / params.m
    B[7, 1] = 1.0 / params.Ixx
    B[9, 2] = 1.0 / params.Iyy
    B[11, 3] = 1.0 / params.Izz
    C = np.zeros((4, 12))
    for row, col in enumerate((0, 2, 4, 10)):
        C[row, col] = 1.0
    return LinearModel(A=A, B=B, C=C)


def numerical_jacobian(params: QuadParams, *, step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference Jacobians (∂f/∂x, ∂f/∂u) of the nonlinear model at hover."""
    x0 = np.zeros(12)
    u0 = np.zeros(4)
    A = np.empty((12, 12))
    B = np.empty((12, 4))
    for i in range(12):
        d = np.zeros(12)
        d[i] = step
        A[:, i] = (input_derivative(x0 + d, u0, params) - input_derivative(x0 - d, u0, params)) / (
            2 * step
        )
    for i in range(4):
        scale = step * (params.m * params.g if i == 0 else 1e-2)
        d = np.zeros(4)
        d[i] = scale
        B[:, i] = (input_derivative(x0, u0 + d, params) - input_derivative(x0, u0 - d, params)) / (
            2 * scale
        )
    return A, B
