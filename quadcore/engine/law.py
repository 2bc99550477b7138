"""The control law over a block of drones: the one place it is written (both loops call it).

The thesis's error states (eqs. 31–34) of each chain, e₁ … e₁₂, the feedback ε = −K e per chain
(eq. 43; with integral action −k₀∫e added), and the input u = (T − m g, τφ, τθ, τψ) with the
hover feedforward (eq. 36 corrected) or the exact one by differential flatness (``flat``), all
by the parameters of the drone the controller was designed for (``CP``). Then the squared rotor
speeds ω² that realise u through the design's inverse mixer (unclipped: the actuators clip).
The flat feedforward's errors (:func:`flat_errors`) are a leaf of their own that the loop hands
down to :func:`control` (``FLAT_ERRORS``, or for a flight without them the stand-in
``HOVER_ONLY``): a flight without flat feedforward does not compile them.

Arrays are a block's flat rows (``layout``): the state ``S``, the references ``R`` and the scratch
``WK``, whose rows (``layout.W_*``) the law fills: the errors (12, then the 4 integrals), the flat
feedforward's reference state and input (16), the input (4) and the commanded ω² (4).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba.core import types

from ..layout import (
    DPHI,
    DPSI,
    DTHETA,
    ESTIMATE,
    G_INT,
    INTEGRALS,
    LANES,
    P_G,
    P_IM,
    P_IXX,
    P_IYY,
    P_IZZ,
    P_M,
    P_MIXINV,
    PHI,
    PSI,
    REF_PSI,
    REF_X,
    REF_Y,
    REF_Z,
    THETA,
    VX,
    VY,
    VZ,
    W_E,
    W_FF,
    W_U,
    W_W2,
    X,
    Y,
    Z,
)
from ..variant import ESTIMATOR, FLAT, INTEGRAL
from .lanes import F1, INLINE, LEAF, I
from .leaves import Leaf

L = LANES
# error state e_i = r − scale·s (eqs. 31–34): its reference row, state row and the scale (1 or ±g)
ERROR_REF = (REF_X, REF_X + 1, REF_X + 2, REF_X + 3, REF_Y, REF_Y + 1, REF_Y + 2, REF_Y + 3, REF_Z, REF_Z + 1, REF_PSI, REF_PSI + 1)
ERROR_STATE = (X, VX, THETA, DTHETA, Y, VY, PHI, DPHI, Z, VZ, PSI, DPSI)
ERROR_G = (0, 0, 1, 1, 0, 0, -1, -1, 0, 0, 0, 0)  # the scale in units of g


@nb.njit(**INLINE)
def errors(w, S, o, R, g, WK):
    """Error states e₁ … e₁₂ (eqs. 31–34) of the state rows from ``o`` (the state, or its estimate)
    into ``WK``'s rows ``W_E``: e = r − s for positions, velocities and yaw, e₃ = ẍ_r − gθ,
    e₇ = ÿ_r + gφ and their rates."""
    for i in range(12):  # (the rows outside the lanes' loop: it vectorises)
        k = 1.0 if ERROR_G[i] == 0 else ERROR_G[i] * g
        r, s, e = ERROR_REF[i] * L, (o + ERROR_STATE[i]) * L, (W_E + i) * L
        for q in range(w):
            WK[e + q] = R[r + q] - k * S[s + q]


@nb.njit(**INLINE)
def inputs(w, flags, R, CP, G, WK):
    """The input u (``WK`` rows ``W_U``) of each lane from its errors (rows ``W_E``, the integrals
    after them with integral action): hover feedforward from ``R``, or the flat feedforward's
    input (rows ``W_FF`` 12 … 15)."""
    g, m, Ixx, Iyy, Izz = CP[P_G], CP[P_M], CP[P_IXX], CP[P_IYY], CP[P_IZZ]
    k = (G[0], G[1], G[2], G[3], G[4], G[5], G[6], G[7], G[8], G[9], G[10], G[11])
    ki = (G[G_INT], G[G_INT + 1], G[G_INT + 2], G[G_INT + 3])
    integral = (flags & INTEGRAL) != 0
    flat = (flags & FLAT) != 0
    E, F, U = W_E * L, W_FF * L, W_U * L
    for q in range(w):
        eps1 = -(k[0] * WK[E + q] + k[1] * WK[E + L + q] + k[2] * WK[E + 2 * L + q] + k[3] * WK[E + 3 * L + q])
        eps2 = -(k[4] * WK[E + 4 * L + q] + k[5] * WK[E + 5 * L + q] + k[6] * WK[E + 6 * L + q] + k[7] * WK[E + 7 * L + q])
        eps3 = -(k[8] * WK[E + 8 * L + q] + k[9] * WK[E + 9 * L + q])
        eps4 = -(k[10] * WK[E + 10 * L + q] + k[11] * WK[E + 11 * L + q])
        if integral:
            eps1 = eps1 - ki[0] * WK[E + 12 * L + q]
            eps2 = eps2 - ki[1] * WK[E + 13 * L + q]
            eps3 = eps3 - ki[2] * WK[E + 14 * L + q]
            eps4 = eps4 - ki[3] * WK[E + 15 * L + q]
        if flat:
            WK[U + q] = WK[F + 12 * L + q] - m * eps3
            WK[U + L + q] = WK[F + 13 * L + q] + (Ixx / g) * eps2
            WK[U + 2 * L + q] = WK[F + 14 * L + q] - (Iyy / g) * eps1
            WK[U + 3 * L + q] = WK[F + 15 * L + q] - Izz * eps4
        else:
            WK[U + q] = m * (R[(REF_Z + 2) * L + q] - eps3)
            WK[U + L + q] = -(Ixx / g) * (R[(REF_Y + 4) * L + q] - eps2)
            WK[U + 2 * L + q] = (Iyy / g) * (R[(REF_X + 4) * L + q] - eps1)
            WK[U + 3 * L + q] = Izz * (R[(REF_PSI + 2) * L + q] - eps4)


@nb.njit(**INLINE)
def rotor_command(w, CP, WK):
    """Squared rotor speeds ω² (unclipped, ``WK`` rows ``W_W2``) that realise the input (rows ``W_U``)
    by the design's inverse mixer."""
    mg = CP[P_M] * CP[P_G]
    mi, U, W2 = P_MIXINV, W_U * L, W_W2 * L
    for q in range(w):
        t, u1, u2, u3 = mg + WK[U + q], WK[U + L + q], WK[U + 2 * L + q], WK[U + 3 * L + q]
        for i in range(4):
            WK[W2 + i * L + q] = CP[mi + 4 * i] * t + CP[mi + 4 * i + 1] * u1 + CP[mi + 4 * i + 2] * u2 + CP[mi + 4 * i + 3] * u3


@nb.njit(**LEAF)
def control(w, flags, S, R, CP, G, WK, flat):
    """The controller of lanes 0 … w − 1: errors of the state (or, with an estimator, of the
    estimate) against the references, the input and the commanded ω², into the scratch ``WK``'s
    rows ``W_E``, ``W_FF``, ``W_U`` and ``W_W2`` (``layout``); with the ``FLAT`` flag the errors
    and the feedforward are ``flat`` 's (``FLAT_ERRORS``, handed down by the loop: compiled only
    where a flight has flat feedforward). Called by the right-hand side (``physics.rates``) and a
    sample's record (``nonlinear.sample``), and compiled once for both (inlined, it was typed
    twice: 1.2 s of a first start)."""
    o = ESTIMATE if flags & ESTIMATOR else 0
    if flags & FLAT:
        flat(w, S, o, R, CP, WK)
    else:
        errors(w, S, o, R, CP[P_G], WK)
    if flags & INTEGRAL:
        for i in range(4):
            e, s = (W_E + 12 + i) * L, (INTEGRALS + i) * L
            for q in range(w):
                WK[e + q] = S[s + q]
    inputs(w, flags, R, CP, G, WK)
    rotor_command(w, CP, WK)


@nb.njit(**INLINE)
def _atan2_jet(y0, y1, y2, x0, x1, x2):
    """atan2(y, x) and its first two time derivatives from those of y and x."""
    d = x0 * x0 + y0 * y0
    n = x0 * y1 - y0 * x1
    dn = x0 * y2 - y0 * x2
    dd = 2.0 * (x0 * x1 + y0 * y1)
    return math.atan2(y0, x0), n / d, (dn * d - n * dd) / (d * d)


@nb.njit(**INLINE)
def flat_state(ref, CP, out):
    """The state and input that fly a reference ``ref`` (4 channels × 5 derivatives) exactly on the
    Newton–Euler model (differential flatness, Mellinger & Kumar 2011): ``out[0:12]`` the
    reference state, ``out[12:16]`` the input u = (T − m g, τφ, τθ, τψ).

    Thrust m‖a + g e_z‖ along the body z axis; with b = Rz(−ψ)(a + g e_z) = ‖·‖ (sθ cφ, −sφ, cθ cφ)
    (thesis eq. 3), θ = atan2(b_x, b_z) and φ = atan2(−b_y, √(b_x² + b_z²)), differentiated
    twice through jerk and snap; torques by Euler's equation inverted, the rotors' gyroscopic
    term from the speeds the torques ask for (one fixed-point pass: I_M is 0.7 % of I_xx).
    """
    g, m, Ixx, Iyy, Izz, IM = CP[P_G], CP[P_M], CP[P_IXX], CP[P_IYY], CP[P_IZZ], CP[P_IM]
    ax, jx, sx = ref[0, 2], ref[0, 3], ref[0, 4]
    ay, jy, sy = ref[1, 2], ref[1, 3], ref[1, 4]
    az, jz, sz = ref[2, 2] + g, ref[2, 3], ref[2, 4]
    psi, dpsi, ddpsi = ref[3, 0], ref[3, 1], ref[3, 2]
    c0, s0 = math.cos(psi), math.sin(psi)
    c1, s1 = -s0 * dpsi, c0 * dpsi
    c2, s2 = -c0 * dpsi * dpsi - s0 * ddpsi, -s0 * dpsi * dpsi + c0 * ddpsi
    bx0 = c0 * ax + s0 * ay
    bx1 = c1 * ax + c0 * jx + s1 * ay + s0 * jy
    bx2 = c2 * ax + 2.0 * c1 * jx + c0 * sx + s2 * ay + 2.0 * s1 * jy + s0 * sy
    by0 = -s0 * ax + c0 * ay
    by1 = -s1 * ax - s0 * jx + c1 * ay + c0 * jy
    by2 = -s2 * ax - 2.0 * s1 * jx - s0 * sx + c2 * ay + 2.0 * c1 * jy + c0 * sy
    th0, th1, th2 = _atan2_jet(bx0, bx1, bx2, az, jz, sz)
    q0 = bx0 * bx0 + az * az
    q1 = 2.0 * (bx0 * bx1 + az * jz)
    q2 = 2.0 * (bx1 * bx1 + bx0 * bx2 + jz * jz + az * sz)
    h0 = math.sqrt(q0)
    h1 = q1 / (2.0 * h0)
    h2 = (q2 - 2.0 * h1 * h1) / (2.0 * h0)
    ph0, ph1, ph2 = _atan2_jet(-by0, -by1, -by2, h0, h1, h2)
    thrust = m * math.sqrt(ax * ax + ay * ay + az * az)
    cf, sf = math.cos(ph0), math.sin(ph0)
    ct, st = math.cos(th0), math.sin(th0)
    # body rates ν = W η̇ and their derivative ν̇ = W η̈ + Ẇ η̇ (the model's eq. 5 and its inverse)
    p = ph1 - st * dpsi
    q = cf * th1 + ct * sf * dpsi
    r = -sf * th1 + cf * ct * dpsi
    v1 = ph2 - st * ddpsi
    v2 = cf * th2 + sf * ct * ddpsi
    v3 = -sf * th2 + cf * ct * ddpsi
    dp = v1 - ct * th1 * dpsi
    dq = v2 - sf * ph1 * th1 + (ct * cf * ph1 - st * sf * th1) * dpsi
    dr = v3 - cf * ph1 * th1 - (sf * ct * ph1 + cf * st * th1) * dpsi
    tphi = Ixx * dp - (Iyy - Izz) * q * r
    tth = Iyy * dq - (Izz - Ixx) * p * r
    tpsi = Izz * dr - (Ixx - Iyy) * p * q
    og = 0.0
    for i in range(4):
        mi = P_MIXINV + 4 * i
        w2 = CP[mi] * thrust + CP[mi + 1] * tphi + CP[mi + 2] * tth + CP[mi + 3] * tpsi
        og += (1.0 if i % 2 == 0 else -1.0) * math.sqrt(max(w2, 0.0))
    tphi += IM * og * q
    tth -= IM * og * p
    for c in range(3):
        out[2 * c] = ref[c, 0]
        out[2 * c + 1] = ref[c, 1]
    out[6], out[7], out[8], out[9], out[10], out[11] = ph0, ph1, th0, th1, psi, dpsi
    out[12], out[13], out[14], out[15] = thrust - m * g, tphi, tth, tpsi


@nb.njit(**LEAF)
def flat_errors(w, S, o, R, CP, WK):
    """Flat feedforward: each lane's reference state and input (:func:`flat_state`) into ``WK``'s rows
    ``W_FF`` and the thesis's error states about that state (equal to eqs. 31–34 at hover) into rows ``W_E``."""
    g = CP[P_G]
    ref = np.empty((4, 5))
    out = np.empty(16)
    for q in range(w):
        for c in range(4):
            for d in range(5):
                ref[c, d] = R[(5 * c + d) * L + q]
        flat_state(ref, CP, out)
        for i in range(16):
            WK[(W_FF + i) * L + q] = out[i]
    # e = r_flat − scale·s with the flat reference state's rows: the hover errors' pattern
    for q in range(w):
        for i in range(12):
            k = 1.0 if ERROR_G[i] == 0 else ERROR_G[i] * g
            WK[(W_E + i) * L + q] = k * (WK[(W_FF + ERROR_STATE[i]) * L + q] - S[(o + ERROR_STATE[i]) * L + q])


FLAT_ERRORS = Leaf(flat_errors, types.void(I, F1, I, F1, F1, F1))
""":func:`flat_errors` as :func:`control` calls it: a leaf of its own, compiled apart from the
right-hand side and a sample's record, and only for flights with flat feedforward (3.5 s of a
first start's compile on the 2-core machine, 2026-12-24: a third of the right-hand side's)."""


@nb.njit(**LEAF)
def _hover_only(w, S, o, R, CP, WK):
    """``FLAT_ERRORS``' stand-in for a flight without flat feedforward (never called)."""


HOVER_ONLY = Leaf(_hover_only, FLAT_ERRORS.sig)
