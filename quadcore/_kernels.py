"""Compiled pieces of the model and controller (numba), shared by the loops in ``_loops``.

Private: the public API is in ``model.py`` and ``simulate.py``.

Packed layouts shared by the kernels
-----------------------------------
- reference terms (see ``tracks.TrackTerms``): ``poly`` (n, 4 channels, 2 powers),
  ``cos_amp``, ``sin_amp`` (n, 4, K) and ``freqs`` (K,), evaluated at τ = t − ``lag[j]``.
  Channels are (x, y, z, ψ); ``ref`` is (4 channels, 5 derivative orders).
- ``phys``: [g, m, Ixx, Iyy, Izz, I_M, omega_max] (SI units).
- ``gains``: 12 numbers, [kx1..kx4, ky1..ky4, kz1, kz2, kψ1, kψ2] with ε = −K e (eq. 43).
- ``mix`` (4, 4): ω² → [T, τφ, τθ, τψ]; ``mix_inv`` its inverse.

The loops take these grouped: :class:`Refs` (the references), :class:`Law` (controller and
model constants) and :class:`Outputs` (the arrays they fill).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba as nb
import numpy as np


class Refs(NamedTuple):
    """The drones' references: terms (``tracks.TrackTerms``) and time lags (n,), s."""

    poly: np.ndarray
    cos_amp: np.ndarray
    sin_amp: np.ndarray
    freqs: np.ndarray
    lag: np.ndarray


class Law(NamedTuple):
    """What the control law and the model need: gains (12,), phys (7,), mix and mix_inv (4, 4)."""

    gains: np.ndarray
    phys: np.ndarray
    mix: np.ndarray
    mix_inv: np.ndarray


class Outputs(NamedTuple):
    """What a flight loop fills: pos, ref, att (n_t, n, 3); state (n_t, n, 12) and rotor
    (n_t, n, 4), or (1, 1, ·) when not recorded; acc (n, N_ACC), columns ACC_*."""

    pos: np.ndarray
    ref: np.ndarray
    att: np.ndarray
    state: np.ndarray
    rotor: np.ndarray
    acc: np.ndarray


# per-drone accumulator columns of Outputs.acc
ACC_TILT = 0  # largest tilt, rad
ACC_TILT_SAMPLE = 1  # the sample it happened at
ACC_TOP_W2 = 2  # largest commanded ω², rad²/s²
ACC_SATURATED = 3  # samples with a command outside [0, ω_max]
ACC_STOPPED = 4  # first sample not reached (−1: flew to the end)
N_ACC = 5

JIT: dict[str, Any] = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")
# The small helpers are inlined into the loops at numba's IR level: without it the nonlinear loop
# runs 4x slower (21 drones 39 ms instead of 9.4). Each inlined copy costs compile time on a
# user's first flight, so the loops keep few call sites (_loops: one RK4 stage call, one recorder).
INLINE: dict[str, Any] = dict(JIT, inline="always")


@nb.njit(**INLINE)
def reference_at(poly, cos_amp, sin_amp, j, freqs, tau, ref_cs, ref):
    """Fill ``ref`` (4, 5) with drone j's channel derivatives of order 0..4 at time ``tau``.

    Terms: a₀ + a₁τ + Σ_k (α_k cos ω_kτ + β_k sin ω_kτ) (``tracks.TrackTerms``, 2 powers).
    """
    for kk in range(freqs.shape[0]):
        ref_cs[0, kk, 0] = math.cos(freqs[kk] * tau)
        ref_cs[0, kk, 1] = math.sin(freqs[kk] * tau)
    reference_from_cs(poly, cos_amp, sin_amp, j, freqs, tau, ref_cs, 0, ref)


@nb.njit(**INLINE)
def reference_from_cs(poly, cos_amp, sin_amp, j, freqs, tau, cs, jc, ref):
    """As :func:`reference_at`, with cos ω_kτ, sin ω_kτ given in ``cs[jc]`` (…, K, 2)."""
    for c in range(4):
        ref[c, 0] = poly[j, c, 0] + poly[j, c, 1] * tau
        ref[c, 1] = poly[j, c, 1]
        ref[c, 2] = 0.0
        ref[c, 3] = 0.0
        ref[c, 4] = 0.0
    for kk in range(freqs.shape[0]):
        w = freqs[kk]
        cw = cs[jc, kk, 0]
        sw = cs[jc, kk, 1]
        w2 = w * w
        for c in range(4):
            a = cos_amp[j, c, kk]
            b = sin_amp[j, c, kk]
            if a == 0.0 and b == 0.0:
                continue
            # derivatives of a cos wτ + b sin wτ: v0, w v1, −w² v0, −w³ v1, w⁴ v0
            v0 = a * cw + b * sw
            v1 = b * cw - a * sw
            ref[c, 0] += v0
            ref[c, 1] += w * v1
            ref[c, 2] -= w2 * v0
            ref[c, 3] -= w2 * w * v1
            ref[c, 4] += w2 * w2 * v0


@nb.njit(**JIT)
def reference_grid(poly, cos_amp, sin_amp, freqs, lag, t, out):
    """References of all drones on a time grid: ``out`` (n_t, n_drones, 4, 5)."""
    ref = np.empty((4, 5))
    cs = np.empty((1, freqs.shape[0], 2))
    for j in range(poly.shape[0]):
        for k in range(t.shape[0]):
            reference_at(poly, cos_amp, sin_amp, j, freqs, t[k] - lag[j], cs, ref)
            for c in range(4):
                for d in range(5):
                    out[k, j, c, d] = ref[c, d]


@nb.njit(**INLINE)
def errors_from_state(s, ref, g, e):
    """Error states e₁..e₁₂ (thesis eqs. 31–34) of state ``s`` against ``ref``."""
    e[0] = ref[0, 0] - s[0]
    e[1] = ref[0, 1] - s[1]
    e[2] = ref[0, 2] - g * s[8]
    e[3] = ref[0, 3] - g * s[9]
    e[4] = ref[1, 0] - s[2]
    e[5] = ref[1, 1] - s[3]
    e[6] = ref[1, 2] + g * s[6]
    e[7] = ref[1, 3] + g * s[7]
    e[8] = ref[2, 0] - s[4]
    e[9] = ref[2, 1] - s[5]
    e[10] = ref[3, 0] - s[10]
    e[11] = ref[3, 1] - s[11]


@nb.njit(**INLINE)
def law_inputs(ex, ey, ez, ep, ref_x4, ref_y4, ref_z2, ref_psi2, gains, phys):
    """The thesis's control law, the one place it is written (eq. 36 corrected, ε = −K e).

    ``ex``, ``ey`` (4 errors each), ``ez``, ``ep`` (2 each) are the chains' error states;
    ``ref_x4``, ``ref_y4`` the references' 4th derivatives, ``ref_z2``, ``ref_psi2`` the 2nd.
    Returns u = (T − m g, τφ, τθ, τψ). Both simulators call it.
    """
    g, m, Ixx, Iyy, Izz = phys[0], phys[1], phys[2], phys[3], phys[4]
    eps1 = -(gains[0] * ex[0] + gains[1] * ex[1] + gains[2] * ex[2] + gains[3] * ex[3])
    eps2 = -(gains[4] * ey[0] + gains[5] * ey[1] + gains[6] * ey[2] + gains[7] * ey[3])
    eps3 = -(gains[8] * ez[0] + gains[9] * ez[1])
    eps4 = -(gains[10] * ep[0] + gains[11] * ep[1])
    return m * (ref_z2 - eps3), -(Ixx / g) * (ref_y4 - eps2), (Iyy / g) * (ref_x4 - eps1), Izz * (ref_psi2 - eps4)


@nb.njit(**INLINE)
def input_law(e, ref, gains, phys, u):
    """:func:`law_inputs` for an error vector ``e`` (12,) and a reference ``ref`` (4, 5), into ``u``."""
    u[0], u[1], u[2], u[3] = law_inputs(
        (e[0], e[1], e[2], e[3]), (e[4], e[5], e[6], e[7]), (e[8], e[9]), (e[10], e[11]),
        ref[0, 4], ref[1, 4], ref[2, 2], ref[3, 2], gains, phys,
    )  # fmt: skip


@nb.njit(**INLINE)
def rotor_command(u, phys, mix_inv, w2):
    """Squared rotor speeds ω² (unclipped) that realise input ``u``."""
    thrust = phys[1] * phys[0] + u[0]
    for i in range(4):
        w2[i] = (
            mix_inv[i, 0] * thrust + mix_inv[i, 1] * u[1] + mix_inv[i, 2] * u[2] + mix_inv[i, 3] * u[3]
        )


@nb.njit(**INLINE)
def nonlinear_rhs(s, w2, phys, mix, ds):
    """Newton–Euler model (eqs. 11–15): ``ds`` = d``s``/dt for clipped squared speeds ``w2``."""
    g, m, Ixx, Iyy, Izz, IM = phys[0], phys[1], phys[2], phys[3], phys[4], phys[5]
    T = mix[0, 0] * w2[0] + mix[0, 1] * w2[1] + mix[0, 2] * w2[2] + mix[0, 3] * w2[3]
    tphi = mix[1, 0] * w2[0] + mix[1, 1] * w2[1] + mix[1, 2] * w2[2] + mix[1, 3] * w2[3]
    tth = mix[2, 0] * w2[0] + mix[2, 1] * w2[1] + mix[2, 2] * w2[2] + mix[2, 3] * w2[3]
    tpsi = mix[3, 0] * w2[0] + mix[3, 1] * w2[1] + mix[3, 2] * w2[2] + mix[3, 3] * w2[3]
    om_gamma = math.sqrt(w2[0]) - math.sqrt(w2[1]) + math.sqrt(w2[2]) - math.sqrt(w2[3])
    phi, dphi, th, dth, psi, dpsi = s[6], s[7], s[8], s[9], s[10], s[11]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(th), math.sin(th)
    cp, sp = math.cos(psi), math.sin(psi)
    a = T / m
    ds[0] = s[1]
    ds[1] = a * (cp * st * cf + sp * sf)
    ds[2] = s[3]
    ds[3] = a * (sp * st * cf - cp * sf)
    ds[4] = s[5]
    ds[5] = a * ct * cf - g
    # body rates ν = W(η) η̇ (eq. 5)
    p = dphi - st * dpsi
    q = cf * dth + ct * sf * dpsi
    r = -sf * dth + cf * ct * dpsi
    # Euler's equation with the rotors' gyroscopic term (eq. 12–13)
    dp = ((Iyy - Izz) * q * r - IM * om_gamma * q + tphi) / Ixx
    dq = ((Izz - Ixx) * p * r + IM * om_gamma * p + tth) / Iyy
    dr = ((Ixx - Iyy) * p * q + tpsi) / Izz
    # η̈ = W⁻¹ (ν̇ − Ẇ η̇)
    v1 = dp + ct * dth * dpsi
    v2 = dq + sf * dphi * dth - (ct * cf * dphi - st * sf * dth) * dpsi
    v3 = dr + cf * dphi * dth + (sf * ct * dphi + cf * st * dth) * dpsi
    tt = st / ct
    ds[6] = dphi
    ds[7] = v1 + sf * tt * v2 + cf * tt * v3
    ds[8] = dth
    ds[9] = cf * v2 - sf * v3
    ds[10] = dpsi
    ds[11] = (sf * v2 + cf * v3) / ct


@nb.njit(**INLINE)
def closed_loop_rhs(s, ref, gains, phys, mix, mix_inv, e, u, w2, ds):
    """Controller + saturation + nonlinear model; returns True where a rotor saturated."""
    errors_from_state(s, ref, phys[0], e)
    input_law(e, ref, gains, phys, u)
    rotor_command(u, phys, mix_inv, w2)
    wmax2 = phys[6] * phys[6]
    sat = False
    for i in range(4):
        if w2[i] < 0.0:
            w2[i] = 0.0
            sat = True
        elif w2[i] > wmax2:
            w2[i] = wmax2
            sat = True
    nonlinear_rhs(s, w2, phys, mix, ds)
    return sat
