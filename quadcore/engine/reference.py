"""The references of a block of drones at one time: their track terms, a plan's blends, the air.

A drone's reference is, per channel c ∈ (x, y, z, ψ), r_c(τ) = a₀ + a₁τ + Σ_k (α_k cos ω_kτ +
β_k sin ω_kτ) at τ = t − lag (``tracks.TrackTerms``), every derivative to the 4th exact. A
planned flight (``plan.Plan``) has P phases of such terms; between two phases the reference
blends as (1 − s) r_a + s r_b with the C⁴ smooth step s (:data:`SMOOTH_STEP`). The phase and
the blend depend on t alone, so they are the same for every drone of a block.

A block's terms ``TB`` hold, per phase p and lane q, the rows ``TERM_ROWS(K)`` at
``(p · rows + row) · LANES + q``: the lag, a₀ and a₁ of the 4 channels, the amplitudes α and β
of each channel's K harmonics, and cos ω_k·lag, sin ω_k·lag; cos ω_kτ then comes from the angle
difference, so each harmonic takes one libm sine and cosine a block, not one a drone.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba.core import types

from ..layout import AIR, LANES, N_DERIV, N_REF
from .lanes import F1, F2, F3, I1, INLINE, JIT, LEAF, F, I
from .leaves import Leaf

L = LANES
T_LAG, T_A0, T_A1, T_HARM = 0, 1, 5, 9  # rows of a phase's terms: lag, a₀ (4), a₁ (4), then the harmonics


@nb.njit(**JIT)
def term_rows(K):
    """Rows of one phase's terms with K harmonics: lag, a₀ and a₁ of 4 channels, α and β of each
    channel's harmonics (rows T_HARM + c·K + k and T_HARM + (4 + c)·K + k), cos ω_k·lag and
    sin ω_k·lag (rows T_HARM + 8K + k and T_HARM + 9K + k)."""
    return T_HARM + 10 * K


# The blend of a formation change: s(u) = 126u⁵ − 420u⁶ + 540u⁷ − 315u⁸ + 70u⁹ rises from 0 to 1
# on [0, 1] with its first four derivatives zero at both ends, so that a reference blended as
# (1 − s) r_a + s r_b is continuous to the 4th derivative (the controller feeds forward x_r⁽⁴⁾).
SMOOTH_STEP = (126.0, -420.0, 540.0, -315.0, 70.0)  # coefficients of u⁵ … u⁹


def _step_table() -> tuple[tuple[float, ...], ...]:
    """Coefficients of s⁽ᵈ⁾(u), d = 0..4, in powers u⁰ … u⁹ (for Horner's scheme)."""
    rows = []
    for d in range(5):
        row = [0.0] * 10
        for i, c in enumerate(SMOOTH_STEP):
            k = 5 + i
            row[k - d] = c * math.factorial(k) / math.factorial(k - d)
        rows.append(tuple(row))
    return tuple(rows)


STEP_TABLE = _step_table()


@nb.njit(**INLINE)
def smooth_step(u, T):
    """s and its first four time derivatives at u = (t − t₀)/T ∈ [0, 1] of a blend lasting T s
    (each row of ``STEP_TABLE`` by Horner's rule, the five side by side)."""
    s0 = s1 = s2 = s3 = s4 = 0.0
    for k in range(9, -1, -1):
        s0 = s0 * u + STEP_TABLE[0][k]
        s1 = s1 * u + STEP_TABLE[1][k]
        s2 = s2 * u + STEP_TABLE[2][k]
        s3 = s3 * u + STEP_TABLE[3][k]
        s4 = s4 * u + STEP_TABLE[4][k]
    return s0, s1 / T, s2 / (T * T), s3 / (T * T * T), s4 / (T * T * T * T)


def lane_terms(poly: np.ndarray, cos_amp: np.ndarray, sin_amp: np.ndarray, freqs: np.ndarray, lag: np.ndarray, phases: int) -> np.ndarray:
    """Every drone's terms as the blocks hold them, drones last: (P, term_rows(K), n), from the
    stacked terms (rows p·n + j: poly (P·n, 4, 2), amplitudes (P·n, 4, K), lag (P·n,))."""
    K = freqs.shape[0]
    n = poly.shape[0] // phases
    out = np.empty((phases, term_rows(K), n))
    by_phase = lambda a: a.reshape(phases, n, *a.shape[1:])  # noqa: E731
    out[:, T_LAG] = by_phase(lag)
    out[:, T_A0 : T_A0 + 4] = by_phase(poly[:, :, 0]).transpose(0, 2, 1)
    out[:, T_A1 : T_A1 + 4] = by_phase(poly[:, :, 1]).transpose(0, 2, 1)
    h = T_HARM
    out[:, h : h + 4 * K] = by_phase(cos_amp).transpose(0, 2, 3, 1).reshape(phases, 4 * K, n)
    out[:, h + 4 * K : h + 8 * K] = by_phase(sin_amp).transpose(0, 2, 3, 1).reshape(phases, 4 * K, n)
    angle = freqs[None, :, None] * out[:, T_LAG][:, None, :]
    out[:, h + 8 * K : h + 9 * K] = np.cos(angle)
    out[:, h + 9 * K : h + 10 * K] = np.sin(angle)
    return out


def active(cos_amp: np.ndarray, sin_amp: np.ndarray, phases: int) -> np.ndarray:
    """(P·4·K,): 1.0 where some drone of phase p has channel c's harmonic k (index (p·4 + c)·K + k), else 0.0."""
    n = cos_amp.shape[0] // phases
    has = (cos_amp != 0.0) | (sin_amp != 0.0)  # (P·n, 4, K)
    return np.ascontiguousarray(has.reshape(phases, n, *has.shape[1:]).any(axis=1), dtype=float).reshape(-1)


@nb.njit(**LEAF)
def load_terms(TT, j0, w, TB):
    """The terms of drones j0 … j0 + w − 1 (``TT`` from :func:`lane_terms`) into a block's ``TB``."""
    P, rows = TT.shape[0], TT.shape[1]
    for p in range(P):
        for r in range(rows):
            o = (p * rows + r) * L
            for q in range(w):
                TB[o + q] = TT[p, r, j0 + q]


@nb.njit(**INLINE)
def _terms_at(t, w, K, freqs, TB, base, act, R):
    """Rows 0 … 19 of ``R``: lanes 0 … w − 1 of one phase's terms (``TB`` from row ``base``) at τ = t − lag;
    a channel's harmonic that no drone has (``act[c K + k]`` zero: ψ on every track) is skipped."""
    b = max(base, 0) * L  # (≥ 0, which numba's indexing cannot see of a row computed at run time)
    for c in range(4):  # (channels outside the lanes' loops: those vectorise)
        r0 = 5 * c * L
        a0, a1 = b + (T_A0 + c) * L, b + (T_A1 + c) * L
        for q in range(w):
            R[r0 + q] = TB[a0 + q] + TB[a1 + q] * (t - TB[b + q])
            R[r0 + L + q] = TB[a1 + q]
            R[r0 + 2 * L + q] = 0.0
            R[r0 + 3 * L + q] = 0.0
            R[r0 + 4 * L + q] = 0.0
    for k in range(K):
        wk = freqs[k]
        w2 = wk * wk
        ct, st = math.cos(wk * t), math.sin(wk * t)
        cl, sl = b + (T_HARM + 8 * K + k) * L, b + (T_HARM + 9 * K + k) * L
        for c in range(4):
            if act[c * K + k] == 0.0:
                continue
            r0 = 5 * c * L
            ia, ib = b + (T_HARM + c * K + k) * L, b + (T_HARM + (4 + c) * K + k) * L
            for q in range(w):
                cw = ct * TB[cl + q] + st * TB[sl + q]  # cos ω(t − lag)
                sw = st * TB[cl + q] - ct * TB[sl + q]  # sin ω(t − lag)
                a, bb = TB[ia + q], TB[ib + q]
                v0 = a * cw + bb * sw
                v1 = bb * cw - a * sw
                R[r0 + q] += v0
                R[r0 + L + q] += wk * v1
                R[r0 + 2 * L + q] -= w2 * v0
                R[r0 + 3 * L + q] -= w2 * wk * v1
                R[r0 + 4 * L + q] += w2 * w2 * v0


@nb.njit(**INLINE)
def phase_at(sched, t):
    """The phase flown at time t (its blend from the phase before may still run)."""
    p = 0
    while p < sched.shape[0] and t >= sched[p, 0]:
        p += 1
    return p


@nb.njit(**INLINE)
def reference(t, w, freqs, sched, act, TB, RB, R):
    """Rows 0 … 19 of ``R`` (N_REF · LANES): lanes 0 … w − 1's references at absolute time t, their
    phase's terms or, inside a blend, r⁽ᵈ⁾ = r_a⁽ᵈ⁾ + Σₖ C(d, k) s⁽ᵏ⁾ (r_b − r_a)⁽ᵈ⁻ᵏ⁾ (Leibniz's
    rule; ``RB`` scratch like R)."""
    K = freqs.shape[0]
    rows = term_rows(K)
    p = phase_at(sched, t)
    blending = p > 0 and t < sched[p - 1, 0] + sched[p - 1, 1]
    for a in range(2 if blending else 1):  # the phase, or the phase blended from (into R) and to (RB)
        ph = p - 1 + a if blending else p
        _terms_at(t, w, K, freqs, TB, ph * rows, act[max(ph, 0) * 4 * K :], RB if a == 1 else R)
    if blending:
        w0, w1, w2, w3, w4 = smooth_step((t - sched[p - 1, 0]) / sched[p - 1, 1], sched[p - 1, 1])
        _blend(w, R, RB, w0, w1, w2, w3, w4)


@nb.njit(**INLINE)
def _blend(w, R, RB, w0, w1, w2, w3, w4):
    """R ← R + Leibniz's blend towards RB with the smooth step's derivatives w0 … w4."""
    for q in range(w):
        for c in range(4):
            o = 5 * c * L
            a0, a1, a2, a3, a4 = R[o + q], R[o + L + q], R[o + 2 * L + q], R[o + 3 * L + q], R[o + 4 * L + q]
            q0, q1, q2 = RB[o + q] - a0, RB[o + L + q] - a1, RB[o + 2 * L + q] - a2
            q3, q4 = RB[o + 3 * L + q] - a3, RB[o + 4 * L + q] - a4
            R[o + q] = a0 + w0 * q0
            R[o + L + q] = a1 + w0 * q1 + w1 * q0
            R[o + 2 * L + q] = a2 + w0 * q2 + 2.0 * w1 * q1 + w2 * q0
            R[o + 3 * L + q] = a3 + w0 * q3 + 3.0 * w1 * q2 + 3.0 * w2 * q1 + w3 * q0
            R[o + 4 * L + q] = a4 + w0 * q4 + 4.0 * w1 * q3 + 6.0 * w2 * q2 + 4.0 * w3 * q1 + w4 * q0


@nb.njit(**LEAF)
def references(t, w, ids, TB, freqs, sched, act, wind, rate, WAKE, RB, R):
    """The references (:func:`reference`) and the air (:func:`air`) of the block's lanes at absolute
    time t into ``R``: the loops' one call for both. ``act`` (P·4·K) 1 where some drone's phase p has
    channel c's harmonic k (``active``)."""
    reference(t, w, freqs, sched, act, TB, RB, R)
    air(t, w, ids, wind, rate, WAKE, R)


@nb.njit(**INLINE)
def air(t, w, ids, wind, rate, WAKE, R):
    """Rows ``AIR`` of ``R``: the wind of each lane's drone (``wind`` (n_t, n, 3) sampled at ``rate``
    Hz, linear between samples and held beyond the ends; one sample: still air) plus the wake it
    stands in (``WAKE``, 3 rows, held over the step)."""
    last = wind.shape[0] - 1
    k, f = 0, 0.0
    x = t * rate
    if last > 0 and x >= last:
        k, f = last - 1, 1.0
    elif last > 0 and x > 0.0:
        k = int(x)
        f = x - k
    for q in range(w):
        j = ids[q]
        for c in range(3):
            o = (AIR + c) * L
            R[o + q] = WAKE[c * L + q]
            if last > 0:
                R[o + q] += wind[k, j, c] + f * (wind[k + 1, j, c] - wind[k, j, c])


REFERENCES = Leaf(references, types.void(F, I, I1, F1, F1, F2, F1, F3, F, F1, F1, F1))
""":func:`references` as both loops call it (``leaves``)."""

assert N_REF == AIR + 3 and N_DERIV == 5
