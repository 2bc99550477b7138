"""One drone's closed loop written from the thesis's equations in matrix form (numpy), independent
of the engine's code: the tests integrate it with ``solve_ivp`` and compare the engine's flights.

State (eq. 16) [x, ẋ, y, ẏ, z, ż, φ, φ̇, θ, θ̇, ψ, ψ̇]; R = Rz(ψ) Ry(θ) Rx(φ) (eq. 3); thrust and
torques from the rotor speeds (eqs. 8–10, T = k Σ ω²); body rates ν = W(η) η̇ (eq. 5); Euler's
equation I ν̇ = −ν × I ν − I_M Ω_Γ (ν × e_z) + τ (eqs. 12–13); η̈ = W⁻¹ (ν̇ − Ẇ η̇); the controller
of eq. 36 (corrected) on the error states of eqs. 31–34 with ε = −K e per chain (eq. 43).
"""

from __future__ import annotations

import numpy as np

CHAIN_ROWS = {"x": (0, 1, 2, 3), "y": (4, 5, 6, 7), "z": (8, 9), "yaw": (10, 11)}


def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    Rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    Ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    Rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    return Rz @ Ry @ Rx


def newton_euler(s: np.ndarray, w2: np.ndarray, p, *, thrust_factor: float = 1.0, air: np.ndarray | None = None) -> np.ndarray:
    """ẋ of the Newton–Euler model at state ``s`` under squared rotor speeds ``w2`` (as given);
    ``thrust_factor`` scales the rotors' thrust (ground effect); ``air`` the air velocity for drag."""
    phi, dphi, th, dth, psi, dpsi = s[6:12]
    w = np.sqrt(np.maximum(w2, 0.0))
    T = p.k * w2.sum() * thrust_factor
    tau = np.array([p.l * p.k * (w2[3] - w2[1]) * thrust_factor, p.l * p.k * (w2[2] - w2[0]) * thrust_factor,
                    p.b * (w2[0] - w2[1] + w2[2] - w2[3])])  # fmt: skip
    acc = rotation(phi, th, psi) @ np.array([0.0, 0.0, T]) / p.m - np.array([0.0, 0.0, p.g])
    if any(p.drag):
        v = s[[1, 3, 5]]
        acc = acc - np.asarray(p.drag) / p.m * (v - (np.zeros(3) if air is None else air))
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    W = np.array([[1, 0, -st], [0, cf, ct * sf], [0, -sf, ct * cf]])
    dW = np.array([[0, 0, -ct * dth], [0, -sf * dphi, -st * dth * sf + ct * cf * dphi], [0, -cf * dphi, -st * dth * cf - ct * sf * dphi]])
    eta_dot = np.array([dphi, dth, dpsi])
    nu = W @ eta_dot
    I = np.diag([p.Ixx, p.Iyy, p.Izz])
    omega_gamma = w[0] - w[1] + w[2] - w[3]
    nu_dot = np.linalg.solve(I, -np.cross(nu, I @ nu) - p.I_M * omega_gamma * np.cross(nu, [0.0, 0.0, 1.0]) + tau)
    eta_ddot = np.linalg.solve(W, nu_dot - dW @ eta_dot)
    ds = np.empty(12)
    ds[0::2] = s[1::2]
    ds[[1, 3, 5]] = acc
    ds[[7, 9, 11]] = eta_ddot
    return ds


def errors(s: np.ndarray, ref: np.ndarray, g: float) -> np.ndarray:
    """The error states e₁ … e₁₂ (eqs. 31–34) of state ``s`` against a reference (4 channels × 5)."""
    x, y, z, psi = ref
    return np.array([x[0] - s[0], x[1] - s[1], x[2] - g * s[8], x[3] - g * s[9],
                     y[0] - s[2], y[1] - s[3], y[2] + g * s[6], y[3] + g * s[7],
                     z[0] - s[4], z[1] - s[5], psi[0] - s[10], psi[1] - s[11]])  # fmt: skip


def control(e: np.ndarray, ref: np.ndarray, design, p, integrals: np.ndarray | None = None) -> np.ndarray:
    """u = (T − m g, τφ, τθ, τψ) of eq. 36 (corrected) with ε = −K e per chain (and −k₀∫e)."""
    eps = []
    for c, (name, rows) in enumerate(CHAIN_ROWS.items()):
        k = design.gains[name]
        own = k[1:] if design.integral else k
        v = -float(np.dot(own, e[list(rows)]))
        if design.integral:
            v -= k[0] * integrals[c]
        eps.append(v)
    x, y, z, psi = ref
    return np.array([p.m * (z[2] - eps[2]), -(p.Ixx / p.g) * (y[4] - eps[1]), (p.Iyy / p.g) * (x[4] - eps[0]), p.Izz * (psi[2] - eps[3])])


def rotor_squares(u: np.ndarray, p) -> np.ndarray:
    """ω² that give thrust T = m g + u₀ and the torques u₁ … u₃ (eqs. 8–10 solved)."""
    T, tphi, tth, tpsi = p.m * p.g + u[0], u[1], u[2], u[3]
    kl = p.k * p.l
    # T = k Σ, τφ = kl (w4 − w2), τθ = kl (w3 − w1), τψ = b (w1 − w2 + w3 − w4)
    A = np.array([[p.k, p.k, p.k, p.k], [0, -kl, 0, kl], [-kl, 0, kl, 0], [p.b, -p.b, p.b, -p.b]])
    return np.linalg.solve(A, [T, tphi, tth, tpsi])
