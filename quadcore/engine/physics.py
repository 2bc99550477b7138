"""The closed loop's right-hand side over a block of drones: one function a term.

:func:`rates` is the whole right-hand side: the controller (``law.command``), then each term in
turn — the actuators (rotor limits, rotor lag), what changes the rotors' thrust (ground
effect), the rigid body (Newton–Euler, thesis eqs. 11–15), the forces of the air (drag in the
wind and the wakes) — then the controller's own states (the error integrals, an estimator's
prediction). Which terms apply is the flight's ``Variant`` (its ``flags``), decided once: a
term whose flag is off is never entered, so a flight without it is the flight without it, bit
for bit.

A new force or actuator model is one function here with its flag's line in :func:`rates`, its
option in ``variant.OPTIONS`` and its parameter declared where it lives (see the README's
"where the next thing goes").
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np
from numba.core import types

from ..layout import (
    AIR,
    DPHI,
    DPSI,
    DTHETA,
    ESTIMATE,
    INTEGRALS,
    LANES,
    N_WORK,
    P_DRAG,
    P_G,
    P_IM,
    P_IXX,
    P_IYY,
    P_IZZ,
    P_M,
    P_MIX,
    P_RADIUS,
    P_TAU,
    P_WMAX,
    PHI,
    PSI,
    ROTORS,
    THETA,
    VX,
    VY,
    VZ,
    W_CS,
    W_E,
    W_GE,
    W_SAT,
    W_U,
    W_W,
    W_W2,
    X,
    Y,
    Z,
)
from ..variant import DRAG, ESTIMATOR, GROUND_EFFECT, INTEGRAL, ROTOR_LAG
from .lanes import F1, INLINE, LEAF, I, sincos
from .law import FLAT_ERRORS, control
from .leaves import Leaf

L = LANES


class Constants(NamedTuple):
    """What the right-hand side reads and never writes: the flown drone's parameters ``P`` and the
    controller's design drone's ``CP`` (``layout.pack_params``), the gains ``G`` (``layout.G_*``),
    and an estimator's correction gain ``K`` (12, ny) and measured states ``idx`` (ny,)."""

    P: np.ndarray
    CP: np.ndarray
    G: np.ndarray
    K: np.ndarray
    idx: np.ndarray


def work() -> np.ndarray:
    """A block's scratch rows (``layout.W_*``), the ground's factor at 1."""
    wk = np.zeros(N_WORK * L)
    wk[W_GE * L : (W_GE + 1) * L] = 1.0
    return wk


@nb.njit(**INLINE)
def actuators(w, flags, S, P, WK, D):
    """The rotors. Each commanded ω² (``WK`` rows ``W_W2``) clipped to [0, ω_max²] (row ``W_SAT`` set
    where one was outside); the rotors turn at the clipped command, or with rotor lag (``P_TAU`` =
    τ > 0) at the speeds ω in the state, which follow the command as ω̇ = (ω_cmd − ω)/τ (first
    order, as RotorPy's multirotor). Rows ``W_W`` get the ω² the rotors turn at."""
    wmax2 = P[P_WMAX] * P[P_WMAX]
    lag = (flags & ROTOR_LAG) != 0
    tau = P[P_TAU]
    W2, W, SAT = W_W2 * L, W_W * L, W_SAT * L
    for q in range(w):
        out = False
        for i in range(4):
            v = WK[W2 + i * L + q]
            out |= (v < 0.0) | (v > wmax2)
            WK[W + i * L + q] = min(max(v, 0.0), wmax2)
        WK[SAT + q] = 1.0 if out else WK[SAT + q]
        if lag:
            for i in range(4):
                om = S[(ROTORS + i) * L + q]
                D[(ROTORS + i) * L + q] = (math.sqrt(WK[W + i * L + q]) - om) / tau
                WK[W + i * L + q] = om * om


@nb.njit(**INLINE)
def ground_effect(w, S, P, WK):
    """The ground's factor (``WK`` row ``W_GE``) on each rotor's thrust at height z (m) above the
    ground z = 0 (Cheeseman and Bennett 1955, a rotor of radius R): 1 / (1 − (R/4z)²). It grows
    without bound as z → R/4, outside the range the formula was derived for, so z is taken no lower
    than R/2 (a factor of at most 4/3)."""
    R = P[P_RADIUS]
    zmin = 0.5 * R
    for q in range(w):
        z = max(S[Z * L + q], zmin)
        a = R / (4.0 * z)
        WK[W_GE * L + q] = 1.0 / (1.0 - a * a)


@nb.njit(**INLINE)
def rigid_body(w, S, P, WK, D):
    """Newton–Euler (eqs. 11–15): the state's rates ``D`` under the rotors' ω² (``WK`` rows ``W_W``):
    thrust and torques by the flown drone's mixer (the thrust and the torques it makes scaled by
    the ground's factor, row ``W_GE``), the rotors' gyroscopic term, Euler's equation and
    η̈ = W⁻¹(ν̇ − Ẇη̇); rows ``W_CS`` get cos and sin of φ, θ, ψ."""
    g, m, Ixx, Iyy, Izz, IM = P[P_G], P[P_M], P[P_IXX], P[P_IYY], P[P_IZZ], P[P_IM]
    mx = P_MIX
    m00, m01, m02, m03 = P[mx], P[mx + 1], P[mx + 2], P[mx + 3]
    m10, m11, m12, m13 = P[mx + 4], P[mx + 5], P[mx + 6], P[mx + 7]
    m20, m21, m22, m23 = P[mx + 8], P[mx + 9], P[mx + 10], P[mx + 11]
    m30, m31, m32, m33 = P[mx + 12], P[mx + 13], P[mx + 14], P[mx + 15]
    W, GE, CS = W_W * L, W_GE * L, W_CS * L
    for a in range(3):  # cos and sin of φ, θ, ψ (the angles outside the lanes' loop: it vectorises)
        src = (PHI + 2 * a) * L
        for q in range(w):
            WK[CS + (2 * a + 1) * L + q], WK[CS + 2 * a * L + q] = sincos(S[src + q])
    for q in range(w):
        w0, w1, w2, w3 = WK[W + q], WK[W + L + q], WK[W + 2 * L + q], WK[W + 3 * L + q]
        ge = WK[GE + q]
        T = (m00 * w0 + m01 * w1 + m02 * w2 + m03 * w3) * ge
        tphi = (m10 * w0 + m11 * w1 + m12 * w2 + m13 * w3) * ge
        tth = (m20 * w0 + m21 * w1 + m22 * w2 + m23 * w3) * ge
        tpsi = m30 * w0 + m31 * w1 + m32 * w2 + m33 * w3
        om_gamma = math.sqrt(w0) - math.sqrt(w1) + math.sqrt(w2) - math.sqrt(w3)
        dphi, dth, dpsi = S[DPHI * L + q], S[DTHETA * L + q], S[DPSI * L + q]
        cf, sf, ct, st = WK[CS + q], WK[CS + L + q], WK[CS + 2 * L + q], WK[CS + 3 * L + q]
        cp, sp = WK[CS + 4 * L + q], WK[CS + 5 * L + q]
        acc = T / m
        # body rates ν = W(η) η̇ (eq. 5)
        p = dphi - st * dpsi
        qq = cf * dth + ct * sf * dpsi
        r = -sf * dth + cf * ct * dpsi
        # Euler's equation with the rotors' gyroscopic term (eqs. 12–13)
        dp = ((Iyy - Izz) * qq * r - IM * om_gamma * qq + tphi) / Ixx
        dq = ((Izz - Ixx) * p * r + IM * om_gamma * p + tth) / Iyy
        dr = ((Ixx - Iyy) * p * qq + tpsi) / Izz
        # η̈ = W⁻¹ (ν̇ − Ẇ η̇)
        v1 = dp + ct * dth * dpsi
        v2 = dq + sf * dphi * dth - (ct * cf * dphi - st * sf * dth) * dpsi
        v3 = dr + cf * dphi * dth + (sf * ct * dphi + cf * st * dth) * dpsi
        tt = st / ct
        D[X * L + q] = S[VX * L + q]
        D[Y * L + q] = S[VY * L + q]
        D[Z * L + q] = S[VZ * L + q]
        D[PHI * L + q] = dphi
        D[THETA * L + q] = dth
        D[PSI * L + q] = dpsi
        D[VX * L + q] = acc * (cp * st * cf + sp * sf)
        D[VY * L + q] = acc * (sp * st * cf - cp * sf)
        D[VZ * L + q] = acc * ct * cf - g
        D[DPHI * L + q] = v1 + sf * tt * v2 + cf * tt * v3
        D[DTHETA * L + q] = cf * v2 - sf * v3
        D[DPSI * L + q] = (sf * v2 + cf * v3) / ct


@nb.njit(**INLINE)
def drag(w, S, R, P, D):
    """Translational drag −(D/m)(v − a) on each axis, ``a`` the air the drone meets (``R`` rows
    ``AIR``: the wind and the wakes); an axis without drag is skipped."""
    for c in range(3):
        d = P[P_DRAG + c]
        if d != 0.0:
            v = (VX + 2 * c) * L
            a = (AIR + c) * L
            for q in range(w):
                D[v + q] -= d * (S[v + q] - R[a + q])


@nb.njit(**INLINE)
def integral_rates(w, WK, D):
    """d/dt of the error integrals: the position (yaw) errors e₁, e₅, e₉, e₁₁ the controller sees."""
    for q in range(w):
        for i, e in enumerate((0, 4, 8, 10)):
            D[(INTEGRALS + i) * L + q] = WK[(W_E + e) * L + q]


@nb.njit(**INLINE)
def estimator_rates(w, S, CP, WK, D):
    """d x̂/dt: the hover model of the drone the controller was designed for, its drag included,
    driven by the commanded input (``WK`` rows ``W_U``; the wind is unknown to it): the positions and
    angles follow their rates; ẍ̂ = gθ̂ − (D/m)ẋ̂, ÿ̂ = −gφ̂ − (D/m)ẏ̂, z̈̂ = u₁/m − (D/m)ż̂; φ̈̂, θ̈̂,
    ψ̈̂ = u₂/Ixx, u₃/Iyy, u₄/Izz."""
    g, m, Ixx, Iyy, Izz = CP[P_G], CP[P_M], CP[P_IXX], CP[P_IYY], CP[P_IZZ]
    d0, d1, d2 = CP[P_DRAG], CP[P_DRAG + 1], CP[P_DRAG + 2]
    o, U = ESTIMATE * L, W_U * L
    for q in range(w):
        for i in range(0, 12, 2):
            D[o + i * L + q] = S[o + (i + 1) * L + q]
        D[o + VX * L + q] = g * S[o + THETA * L + q] - d0 * S[o + VX * L + q]
        D[o + VY * L + q] = -g * S[o + PHI * L + q] - d1 * S[o + VY * L + q]
        D[o + VZ * L + q] = WK[U + q] / m - d2 * S[o + VZ * L + q]
        D[o + DPHI * L + q] = WK[U + L + q] / Ixx
        D[o + DTHETA * L + q] = WK[U + 2 * L + q] / Iyy
        D[o + DPSI * L + q] = WK[U + 3 * L + q] / Izz


@nb.njit(**LEAF)
def rates(w, flags, S, R, P, CP, G, WK, D, flat):
    """The closed loop's right-hand side D = dS/dt of lanes 0 … w − 1 at state ``S`` and references
    ``R`` (the parameters of the flown drone ``P`` and of the design ``CP``, the gains ``G``, the
    scratch ``WK``): the controller (``law.control``, ``flat`` its flat feedforward), then each
    term; the scratch's ``W_SAT`` row is set to 1 where a rotor of the lane saturated (left as it
    was elsewhere).

    The one place the terms are called: a new one is its function above and its flag's line here."""
    control(w, flags, S, R, CP, G, WK, flat)
    actuators(w, flags, S, P, WK, D)
    if flags & GROUND_EFFECT:
        ground_effect(w, S, P, WK)
    rigid_body(w, S, P, WK, D)
    if flags & DRAG:
        drag(w, S, R, P, D)
    if flags & INTEGRAL:
        integral_rates(w, WK, D)
    if flags & ESTIMATOR:
        estimator_rates(w, S, CP, WK, D)


RATES = Leaf(rates, types.void(I, I, F1, F1, F1, F1, F1, F1, F1, FLAT_ERRORS.type))
""":func:`rates` as the nonlinear loop calls it (``leaves``)."""
