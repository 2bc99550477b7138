"""The nonlinear loop of an estimator's flight, vectorised over drones (numba).

An estimator that measures at every sample forces one integrator step a sample (its estimate
jumps there), three or four right-hand sides of 24 or 28 numbers each: the flights the scalar
loop (``_loops.nonlinear_range``) is slowest at. Here a block of drones is held as structure of
arrays, (quantity, drone), as in ``_loops.linear_block``, so that the arithmetic of the
controller, the rotors, the Newton–Euler model and the estimate runs over drones in SIMD lanes,
the sines and cosines too (:func:`sincos`, Cephes's algorithm, within 2 units in the last place of
libm's). Every other operation is the scalar loop's, in its order: the flights are the scalar
loop's to rounding (3e-14 m apart over 30 s; with libm's sin and cos, one drone at a time, they
were bit for bit the same), and so are its rare paths, taken one drone at a time by the scalar
code itself: a step in which a rotor saturates is redone in ``REFINE`` pieces, and a drone that
diverges stops there (tests/test_lanes.py).

Taken where the scalar loop would take one step a sample (``per_step`` = ``n_sub`` = 1) with hover
feedforward; flat feedforward's per-drone inversion, and flights with coarser steps, keep the
scalar loop.

A block's arrays are flat, ``A[row * LANES + q]`` for lane q, so that every row sits at a distance
from the others known when compiling: LLVM then proves the rows of different arrays apart with
one runtime check per pair of arrays (with rows a runtime shape apart it needed one per pair of
rows, gave up, and left the loops scalar: 36 against 14 ns a drone for the controller, in one
process). State rows: the estimate x̂ (``EST``), the state x (``STATE``), the error integrals
(``INTEGRALS``, with integral action): not the scalar state's order (x, ∫e, x̂), which puts x̂ at
a row that depends on the option. Reference rows: ``5 c + d`` for channel c's derivative d,
then the wind (``WIND``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba.extending import overload

from ._kernels import (
    ACC_SATURATED,
    ACC_STOPPED,
    ACC_TILT,
    ACC_TILT_SAMPLE,
    ACC_TOP_W2,
    INLINE,
    JIT,
    _on,
    accelerations,
    keep_alive,
    law_inputs,
    uncounted,
    uncounted_each,
    wind_place,
)
from ._loops import REFINE, _ref, _reset, _rhs_call, _rk4, measurement_due, rk3_on

LANES = 64  # drones flown together (per-call costs are shared by them; a block's arrays ~0.1 MB stay in L2)
L = LANES
EST, STATE, INTEGRALS = 0, 12, 24  # the state rows (see above)
WIND = 20  # the reference rows 20-22: the wind at that time


def integrals_of(S, q, integral):  # pragma: no cover - compiled via its overload
    """Lane q's error integrals (zeros without integral action)."""
    raise NotImplementedError


@overload(integrals_of, inline="always")
def _integrals_of(S, q, integral):
    if not _on(integral):
        return lambda S, q, integral: (0.0, 0.0, 0.0, 0.0)
    return lambda S, q, integral: (S[(INTEGRALS + 0) * L + q], S[(INTEGRALS + 1) * L + q], S[(INTEGRALS + 2) * L + q],
                                   S[(INTEGRALS + 3) * L + q])  # fmt: skip


# sin and cos as Cephes computes them (S. L. Moshier's sin.c: the octant by x·4/π, the argument
# reduced by π/4 in three parts, degree-13 and -14 polynomials on [−π/4, π/4]), written without a
# branch so that a lanes' loop of them vectorises: 4.7-5.1 ns a pair of a drone against 21.4 ns for
# libm's sin and cos (numba's calls, one drone at a time), within 2 units in the last place of them
# (tests/test_lanes.py). A third of the estimator's loop was libm's sincos.
_FOPI = 1.27323954473516268615  # 4/π
_DP1, _DP2, _DP3 = 7.85398125648498535156e-1, 3.77489470793079817668e-8, 2.69515142907905952645e-15
_S = (1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6, -1.98412698295895385996e-4,
      8.33333333332211858878e-3, -1.66666666666666307295e-1)  # fmt: skip
_C = (-1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7, 2.48015872888517045348e-5,
      -1.38888888888730564116e-3, 4.16666666666665929218e-2)  # fmt: skip


@nb.njit(**INLINE)
def sincos(x):
    """(sin x, cos x) for |x| up to about 10⁸ (Cephes's reduction; see above)."""
    ax = abs(x)
    y = math.floor(ax * _FOPI)
    j = np.int64(y)
    odd = (j & 1) == 1  # to the even octant above: z in [−π/4, π/4]
    j = j + 1 if odd else j
    y = y + 1.0 if odd else y
    j = j & 7
    flip = j > 3
    j = j - 4 if flip else j
    z = ((ax - y * _DP1) - y * _DP2) - y * _DP3
    zz = z * z
    ps = z + z * zz * (((((_S[0] * zz + _S[1]) * zz + _S[2]) * zz + _S[3]) * zz + _S[4]) * zz + _S[5])
    pc = 1.0 - 0.5 * zz + zz * zz * (((((_C[0] * zz + _C[1]) * zz + _C[2]) * zz + _C[3]) * zz + _C[4]) * zz + _C[5])
    swap = (j == 1) | (j == 2)
    s = pc if swap else ps
    c = ps if swap else pc
    return (-s if flip != (x < 0.0) else s), (-c if flip != (j > 1) else c)


@nb.njit(**INLINE)
def _numbers7(a):
    return (a[0], a[1], a[2], a[3], a[4], a[5], a[6])


@nb.njit(**INLINE)
def _row(i):
    """Row i's offset i·L in a block's array. ``max`` tells LLVM what it cannot see of a row computed
    at run time, that it is never negative: else it wraps each lane's index (numba's negative
    indexing) and the lanes' loop reads and writes them one by one in gathers and scatters."""
    return max(i, 0) * L


@nb.njit(**INLINE)
def _numbers(a):
    """The 16 entries of a (4, 4) array, row by row, as numbers (not reads of an array that a
    loop's stores might alias, which would keep the loop scalar)."""
    return (a[0, 0], a[0, 1], a[0, 2], a[0, 3], a[1, 0], a[1, 1], a[1, 2], a[1, 3],
            a[2, 0], a[2, 1], a[2, 2], a[2, 3], a[3, 0], a[3, 1], a[3, 2], a[3, 3])  # fmt: skip


@nb.njit(**INLINE)
def _row_of(i, ns):
    """The block row of scalar state index i (state of ``ns`` numbers: x, [∫e,] x̂)."""
    if i < 12:
        return STATE + i
    if i < ns - 12:
        return INTEGRALS + i - 12
    return EST + i - (ns - 12)


@nb.njit(**INLINE)
def _command(w, S, R, law, U, W2):
    """The controller (``_kernels.control_input`` on the estimate, hover feedforward) and the
    squared rotor speeds it asks for (unclipped), lanes 0..w−1."""
    cp = _numbers7(law.cphys)
    gn = law.gains
    gains = (gn[0], gn[1], gn[2], gn[3], gn[4], gn[5], gn[6], gn[7], gn[8], gn[9], gn[10], gn[11], gn[12], gn[13], gn[14], gn[15])
    mi = _numbers(law.mix_inv)
    g = cp[0]
    X = EST
    for q in range(w):
        zi = integrals_of(S, q, law.integral)
        u0, u1, u2, u3 = law_inputs(
            (R[0 * L + q] - S[(X + 0) * L + q], R[1 * L + q] - S[(X + 1) * L + q],
             R[2 * L + q] - g * S[(X + 8) * L + q], R[3 * L + q] - g * S[(X + 9) * L + q]),
            (R[5 * L + q] - S[(X + 2) * L + q], R[6 * L + q] - S[(X + 3) * L + q],
             R[7 * L + q] + g * S[(X + 6) * L + q], R[8 * L + q] + g * S[(X + 7) * L + q]),
            (R[10 * L + q] - S[(X + 4) * L + q], R[11 * L + q] - S[(X + 5) * L + q]),
            (R[15 * L + q] - S[(X + 10) * L + q], R[16 * L + q] - S[(X + 11) * L + q]),
            zi, law.integral, R[4 * L + q], R[9 * L + q], R[12 * L + q], R[17 * L + q], gains, cp,
        )  # fmt: skip
        U[0 * L + q] = u0
        U[1 * L + q] = u1
        U[2 * L + q] = u2
        U[3 * L + q] = u3
        thrust = cp[1] * cp[0] + u0
        W2[0 * L + q] = mi[0] * thrust + mi[1] * u1 + mi[2] * u2 + mi[3] * u3
        W2[1 * L + q] = mi[4] * thrust + mi[5] * u1 + mi[6] * u2 + mi[7] * u3
        W2[2 * L + q] = mi[8] * thrust + mi[9] * u1 + mi[10] * u2 + mi[11] * u3
        W2[3 * L + q] = mi[12] * thrust + mi[13] * u1 + mi[14] * u2 + mi[15] * u3


@nb.njit(**INLINE)
def _rhs(w, ns, S, R, law, CS, U, W2, SAT, D):
    """``_kernels.closed_loop_rhs`` of lanes 0..w−1: D = dS/dt; SAT[q] set to 1 where a rotor of
    lane q saturated (left as it was elsewhere)."""
    _command(w, S, R, law, U, W2)
    X = STATE
    for a in range(3):  # cos and sin of φ, θ, ψ into rows 2a, 2a + 1 (one site of sincos: each costs compiling)
        src, c, s = _row(X + 6 + 2 * a), _row(2 * a), _row(2 * a + 1)
        for q in range(w):
            CS[s + q], CS[c + q] = sincos(S[src + q])
    ph = _numbers7(law.phys)  # (numbers, as _numbers)
    wmax2 = ph[6] * ph[6]
    mix = _numbers(law.mix)
    for q in range(w):
        sat = False
        w0, w1, w2, w3 = W2[0 * L + q], W2[1 * L + q], W2[2 * L + q], W2[3 * L + q]
        if w0 < 0.0:
            w0, sat = 0.0, True
        elif w0 > wmax2:
            w0, sat = wmax2, True
        if w1 < 0.0:
            w1, sat = 0.0, True
        elif w1 > wmax2:
            w1, sat = wmax2, True
        if w2 < 0.0:
            w2, sat = 0.0, True
        elif w2 > wmax2:
            w2, sat = wmax2, True
        if w3 < 0.0:
            w3, sat = 0.0, True
        elif w3 > wmax2:
            w3, sat = wmax2, True
        SAT[q] = 1.0 if sat else SAT[q]  # (a store each lane: a conditional one is not vectorised)
        # thrust, torques and Ω_Γ as _kernels.nonlinear_rhs has them, then its accelerations
        T = mix[0] * w0 + mix[1] * w1 + mix[2] * w2 + mix[3] * w3
        tphi = mix[4] * w0 + mix[5] * w1 + mix[6] * w2 + mix[7] * w3
        tth = mix[8] * w0 + mix[9] * w1 + mix[10] * w2 + mix[11] * w3
        tpsi = mix[12] * w0 + mix[13] * w1 + mix[14] * w2 + mix[15] * w3
        om_gamma = math.sqrt(w0) - math.sqrt(w1) + math.sqrt(w2) - math.sqrt(w3)
        dphi, dth, dpsi = S[(X + 7) * L + q], S[(X + 9) * L + q], S[(X + 11) * L + q]
        cf, sf, ct, st = CS[0 * L + q], CS[1 * L + q], CS[2 * L + q], CS[3 * L + q]
        cp, sp = CS[4 * L + q], CS[5 * L + q]
        D[(X + 0) * L + q] = S[(X + 1) * L + q]
        D[(X + 2) * L + q] = S[(X + 3) * L + q]
        D[(X + 4) * L + q] = S[(X + 5) * L + q]
        D[(X + 6) * L + q] = dphi
        D[(X + 8) * L + q] = dth
        D[(X + 10) * L + q] = dpsi
        ax, ay, az, aphi, ath, apsi = accelerations(T, tphi, tth, tpsi, om_gamma, cf, sf, ct, st, cp, sp, dphi, dth, dpsi, ph)
        D[(X + 1) * L + q] = ax
        D[(X + 3) * L + q] = ay
        D[(X + 5) * L + q] = az
        D[(X + 7) * L + q] = aphi
        D[(X + 9) * L + q] = ath
        D[(X + 11) * L + q] = apsi
    drag = law.drag
    for c in range(3):  # translational drag −(D/m)(v − w), skipped without drag as in the scalar loop
        dc = drag[c]
        if dc != 0.0:
            v = _row(X + 2 * c + 1)
            for q in range(w):
                D[v + q] -= dc * (S[v + q] - R[(WIND + c) * L + q])
    E = EST
    if ns == 28:  # the error integrals' rates: the estimate's errors e₁, e₅, e₉, e₁₁
        for q in range(w):
            D[(INTEGRALS + 0) * L + q] = R[0 * L + q] - S[(E + 0) * L + q]
            D[(INTEGRALS + 1) * L + q] = R[5 * L + q] - S[(E + 2) * L + q]
            D[(INTEGRALS + 2) * L + q] = R[10 * L + q] - S[(E + 4) * L + q]
            D[(INTEGRALS + 3) * L + q] = R[15 * L + q] - S[(E + 10) * L + q]
    c0, c1, c2, c3, c4 = law.cphys[0], law.cphys[1], law.cphys[2], law.cphys[3], law.cphys[4]
    d0, d1, d2 = law.cdrag[0], law.cdrag[1], law.cdrag[2]
    for q in range(w):  # _kernels.estimator_rates
        D[(E + 0) * L + q] = S[(E + 1) * L + q]
        D[(E + 1) * L + q] = c0 * S[(E + 8) * L + q] - d0 * S[(E + 1) * L + q]
        D[(E + 2) * L + q] = S[(E + 3) * L + q]
        D[(E + 3) * L + q] = -c0 * S[(E + 6) * L + q] - d1 * S[(E + 3) * L + q]
        D[(E + 4) * L + q] = S[(E + 5) * L + q]
        D[(E + 5) * L + q] = U[0 * L + q] / c1 - d2 * S[(E + 5) * L + q]
        D[(E + 6) * L + q] = S[(E + 7) * L + q]
        D[(E + 7) * L + q] = U[1 * L + q] / c2
        D[(E + 8) * L + q] = S[(E + 9) * L + q]
        D[(E + 9) * L + q] = U[2 * L + q] / c3
        D[(E + 10) * L + q] = S[(E + 11) * L + q]
        D[(E + 11) * L + q] = U[3 * L + q] / c4


@nb.njit(**INLINE)
def _to_lane(ref, R, q):
    """A scalar loop's ``ref`` (9, 5; the wind in row 8) into lane q of a reference block."""
    for c in range(4):
        for d in range(5):
            R[(5 * c + d) * L + q] = ref[c, d]
    for c in range(3):
        R[(WIND + c) * L + q] = ref[8, c]


def references(w, j0, refs, alive, t0, h, cs, ref, TB, TAU, CSK, RM, R1):  # pragma: no cover - compiled via its overload
    """The references of the live lanes at their τ + h/2 and τ + h, τ = t₀ − lag (the scalar loop's
    t₀ + q·h − lag of its only sub-step, q = 0), into RM and R1 with the wind then."""
    raise NotImplementedError


@overload(references, inline="always")
def _references(w, j0, refs, alive, t0, h, cs, ref, TB, TAU, CSK, RM, R1):
    if _on(refs.types[refs.fields.index("sched")]):  # a plan's blends: the scalar loop's own, drone by drone

        def planned(w, j0, refs, alive, t0, h, cs, ref, TB, TAU, CSK, RM, R1):
            for q in range(w):
                if alive[q]:
                    ts = t0 - refs.lag[j0 + q]
                    _to_lane(_ref(refs, j0 + q, ts + 0.5 * h, cs, ref), RM, q)
                    _to_lane(_ref(refs, j0 + q, ts + h, cs, ref), R1, q)

        return planned

    def terms(w, j0, refs, alive, t0, h, cs, ref, TB, TAU, CSK, RM, R1):
        K = refs.freqs.shape[0]
        wind = refs.wind[:, j0:]  # (a view from the block's first drone: its lanes' indices are never negative)
        for q in range(w):
            TAU[q] = (t0 - TB[q]) + 0.5 * h
        _terms_at(w, K, TB, refs.freqs, TAU, CSK, RM)
        _wind_at(w, wind, refs.wrate, TB, TAU, RM)
        for q in range(w):
            TAU[q] = (t0 - TB[q]) + h
        _terms_at(w, K, TB, refs.freqs, TAU, CSK, R1)
        _wind_at(w, wind, refs.wrate, TB, TAU, R1)

    return terms


@nb.njit(**JIT)
def terms_block(w, j0, refs, TB):
    """The block's reference terms lane by lane, ``TB`` (9 + 8 K rows): the lags, poly[:, c, 0] and
    poly[:, c, 1] (rows 1-4, 5-8), then the cosine and the sine amplitudes of channel c's harmonic k
    (rows 9 + c K + k, 9 + (4 + c) K + k): the references' sums then read rows, not drones' strides."""
    K = refs.freqs.shape[0]
    for q in range(w):
        j = j0 + q
        TB[q] = refs.lag[j]
        for c in range(4):
            TB[(1 + c) * L + q] = refs.poly[j, c, 0]
            TB[(5 + c) * L + q] = refs.poly[j, c, 1]
            for kk in range(K):
                TB[(9 + c * K + kk) * L + q] = refs.cos_amp[j, c, kk]
                TB[(9 + (4 + c) * K + kk) * L + q] = refs.sin_amp[j, c, kk]


@nb.njit(**JIT)
def _terms_at(w, K, TB, freqs, TAU, CSK, R):
    """``_kernels.reference_at`` of each lane q at TAU[q] (terms ``TB``, see :func:`terms_block`), over
    lanes: the same sums in the same order (a term whose amplitudes are both zero is skipped, as there)."""
    for kk in range(K):
        f = freqs[kk]
        ic, js = _row(2 * kk), _row(2 * kk + 1)
        for q in range(w):
            CSK[js + q], CSK[ic + q] = sincos(f * TAU[q])
    for c in range(4):
        r0, r1, r2, r3, r4 = _row(5 * c), _row(5 * c + 1), _row(5 * c + 2), _row(5 * c + 3), _row(5 * c + 4)
        p0, p1 = _row(1 + c), _row(5 + c)
        for q in range(w):
            R[r0 + q] = TB[p0 + q] + TB[p1 + q] * TAU[q]
            R[r1 + q] = TB[p1 + q]
            R[r2 + q] = 0.0
            R[r3 + q] = 0.0
            R[r4 + q] = 0.0
        for kk in range(K):
            wk = freqs[kk]
            w2 = wk * wk
            ia, ib, ic, js = _row(9 + c * K + kk), _row(9 + (4 + c) * K + kk), _row(2 * kk), _row(2 * kk + 1)
            for q in range(w):
                a = TB[ia + q]
                b = TB[ib + q]
                cw = CSK[ic + q]
                sw = CSK[js + q]
                v0 = a * cw + b * sw
                v1 = b * cw - a * sw
                on = (a != 0.0) | (b != 0.0)  # (no branch: the lanes' loop stays vectorised)
                R[r0 + q] = R[r0 + q] + v0 if on else R[r0 + q]
                R[r1 + q] = R[r1 + q] + wk * v1 if on else R[r1 + q]
                R[r2 + q] = R[r2 + q] - w2 * v0 if on else R[r2 + q]
                R[r3 + q] = R[r3 + q] - w2 * wk * v1 if on else R[r3 + q]
                R[r4 + q] = R[r4 + q] + w2 * w2 * v0 if on else R[r4 + q]


@nb.njit(**JIT)
def _wind_at(w, wind, wrate, TB, TAU, R):
    """``_kernels.wind_into`` of each lane q at t = TAU[q] + lag (``wind`` from the block's first drone on)."""
    if wind.shape[0] < 2:
        for c in range(3):
            for q in range(w):
                R[(WIND + c) * L + q] = 0.0
        return
    last = wind.shape[0] - 1
    for q in range(w):  # _kernels.wind_sample
        k, f = wind_place((TAU[q] + TB[q]) * wrate, last)
        for c in range(3):
            R[(WIND + c) * L + q] = wind[k, q, c] + f * (wind[k + 1, q, c] - wind[k, q, c])


@nb.njit(**JIT)
def _record(k, j0, w, S, R, law, alive, U, W2, out):
    """Sample k of the live lanes (``_loops._record`` for each): outputs and accumulators."""
    _command(w, S, R, law, U, W2)
    acc = out.acc
    wmax2 = law.phys[6] * law.phys[6]
    X = STATE
    for q in range(w):
        if not alive[q]:
            continue
        j = j0 + q
        sat = False
        top = 0.0
        for i in range(4):
            v = W2[i * L + q]
            if v < 0.0 or v > wmax2:
                sat = True
            if v > top:
                top = v
        if sat:
            acc[j, ACC_SATURATED] += 1.0
        if top > acc[j, ACC_TOP_W2]:
            acc[j, ACC_TOP_W2] = top
        for c in range(3):
            out.ref[k, j, c] = R[5 * c * L + q]
        phi, th = S[(X + 6) * L + q], S[(X + 8) * L + q]
        out.pos[k, j, 0] = S[(X + 0) * L + q]
        out.pos[k, j, 1] = S[(X + 2) * L + q]
        out.pos[k, j, 2] = S[(X + 4) * L + q]
        out.att[k, j, 0] = phi
        out.att[k, j, 1] = th
        out.att[k, j, 2] = S[(X + 10) * L + q]
        if out.state.shape[0] > 1:
            for i in range(12):
                out.state[k, j, i] = S[(X + i) * L + q]
        if out.rotor.shape[0] > 1:
            for i in range(4):
                out.rotor[k, j, i] = math.sqrt(min(max(W2[i * L + q], 0.0), wmax2))
        if out.est.shape[0] > 1:
            for i in range(12):
                out.est[k, j, i] = S[(EST + i) * L + q]
        r2 = phi * phi + th * th
        if r2 > acc[j, ACC_TILT] * acc[j, ACC_TILT]:
            tilt = math.acos(min(1.0, max(-1.0, math.cos(phi) * math.cos(th))))
            if tilt > acc[j, ACC_TILT]:
                acc[j, ACC_TILT] = tilt
                acc[j, ACC_TILT_SAMPLE] = k


@nb.njit(**JIT)
def _measure(w, S, noise, m, j0, law, RES, ACC):
    """``_kernels.measure`` of lanes 0..w−1 at measurement m: x̂ += K (C x + v − C x̂), each lane's
    sums in the scalar loop's order (``ACC`` a row of scratch)."""
    idx, K = law.est_idx, law.est_gain
    ny = idx.shape[0]
    v = noise[m, j0:]  # (a view from the block's first drone: its lanes' indices are never negative)
    for r in range(ny):
        a, b, o = _row(STATE + idx[r]), _row(EST + idx[r]), _row(r)
        for q in range(w):
            RES[o + q] = S[a + q] + v[q, r] - S[b + q]
    for i in range(12):
        for q in range(w):
            ACC[q] = 0.0
        for r in range(ny):
            k, o = K[i, r], _row(r)
            for q in range(w):
                ACC[q] += k * RES[o + q]
        o = _row(EST + i)
        for q in range(w):
            S[o + q] += ACC[q]


@nb.njit(**JIT)
def _refined(j, q, ns, S, SN, R1, refs, law, ts, h, cs, s, k1, snew, stages, tmp, e, u, w2, wk, rm, r1, rq):
    """Lane q's step redone as the scalar loop does where a rotor saturated inside it: ``REFINE``
    RK pieces of drone j by the scalar code, into SN; R1 gets the reference the scalar loop ends on."""
    for i in range(ns):
        s[i] = S[_row_of(i, ns) * L + q]
    hr = h / REFINE
    for r in range(REFINE):
        tr = ts + r * hr
        _rhs_call(s, _ref(refs, j, tr, cs, rq), law, e, u, w2, wk, k1)
        _ref(refs, j, tr + 0.5 * hr, cs, rm)
        _ref(refs, j, tr + hr, cs, r1)
        _rk4(hr, s, k1, law, rm, r1, e, u, w2, wk, stages, tmp, snew)
        for i in range(ns):
            s[i] = snew[i]
    for i in range(ns):
        SN[_row_of(i, ns) * L + q] = s[i]
    _to_lane(r1, R1, q)


@nb.njit(**JIT)
def estimator_block(j0, j1, refs, law, s0, dt, n_samples, err_bound, out):
    """``_loops.nonlinear_range`` with ``per_step`` = ``n_sub`` = 1 (one RK4 or, where ``rk3_on``,
    Kutta third-order step a sample) for an estimator's flight with hover feedforward, drones
    j0..j1 (at most ``LANES``) as one block: the same flights, to rounding."""
    refs, law = uncounted(refs), uncounted(law)
    w = j1 - j0
    ns = s0.shape[1]
    K = refs.freqs.shape[0]
    h = dt
    n = ns * L
    S = np.zeros(n)
    SN = np.zeros(n)
    F = np.zeros(n)
    TMP = np.zeros(n)
    K2 = np.zeros(n)
    K3 = np.zeros(n)
    K4 = np.zeros(n)
    RM = np.zeros(23 * L)
    R1 = np.zeros(23 * L)
    CS = np.empty(6 * L)
    U = np.empty(4 * L)
    W2 = np.empty(4 * L)
    SAT = np.empty(L)
    FIN = np.empty(L)
    TAU = np.empty(L)
    CSK = np.empty(2 * K * L)
    TB = np.zeros((9 + 8 * K) * L)
    RES = np.empty(max(law.est_idx.shape[0], 1) * L)
    alive = np.empty(L, dtype=np.bool_)
    # one drone's working arrays, for the references and the scalar loop's rare paths
    s = np.empty(ns)
    k1 = np.empty(ns)
    snew = np.empty(ns)
    stages = np.empty((3, ns))
    tmp = np.empty(ns)
    wk = np.empty(16)
    e = np.empty(12)
    u = np.empty(4)
    w2 = np.empty(4)
    cs = np.empty((1, K, 2))
    ref = np.empty((9, 5))
    rm = np.empty((9, 5))
    r1 = np.empty((9, 5))
    rq = np.empty((9, 5))
    held = (S, SN, F, TMP, K2, K3, K4, RM, R1, CS, U, W2, SAT, FIN, TAU, CSK, TB, RES, s, k1, snew, stages, tmp, wk, e, u, w2, cs, ref, rm, r1, rq)
    S, SN, F, TMP, K2, K3, K4, RM, R1, CS, U, W2, SAT, FIN, TAU, CSK, TB, RES = uncounted_each(held[:18])
    s, k1, snew, stages, tmp, wk, e, u, w2, cs, ref, rm, r1, rq = uncounted_each(held[18:])
    _reset(out.acc, j0, j1)
    terms_block(w, j0, refs, TB)
    for q in range(w):
        j = j0 + q
        alive[q] = True
        _to_lane(_ref(refs, j, -refs.lag[j], cs, ref), R1, q)
        for i in range(ns):
            S[_row_of(i, ns) * L + q] = s0[j, i]
    rk3 = rk3_on(law)
    n_stages = 2 if rk3 else 3
    n_macro = n_samples - 1
    X = STATE
    _record(0, j0, w, S, R1, law, alive, U, W2, out)
    for step in range(n_macro):
        t0 = step * h
        # the right-hand sides of a step from one site (inlined: called, each passed ``law``'s 15
        # arrays; one site: each inlined copy costs an estimator's first flight seconds of compiling):
        # stage 0 is f at the state the step starts from (the last step's end, after its measurement,
        # with the reference there: RM and R1 are then made for this step), then _loops._rk4's stages
        # over the whole arrays, from index 0 (from i·L LLVM did not see the indices were never negative
        # and wrapped them lane by lane in gathers and scatters, a third of the loop)
        for st in range(n_stages + 1):
            src, rs, dst = S, R1, F
            if st == 1:
                references(w, j0, refs, alive, t0, h, cs, ref, TB, TAU, CSK, RM, R1)
                for q in range(w):
                    SAT[q] = 0.0  # (stage 0's saturation is the scalar loop's F's: not counted)
                for q in range(n):  # (the lanes past w hold zeros)
                    TMP[q] = S[q] + 0.5 * h * F[q]
                src, rs, dst = TMP, RM, K2
            elif st == 2 and rk3:
                for q in range(n):
                    TMP[q] = S[q] + h * (2.0 * K2[q] - F[q])
                src, rs, dst = TMP, R1, K3
            elif st == 2:
                for q in range(n):
                    TMP[q] = S[q] + 0.5 * h * K2[q]
                src, rs, dst = TMP, RM, K3
            elif st == 3:
                for q in range(n):
                    TMP[q] = S[q] + h * K3[q]
                src, rs, dst = TMP, R1, K4
            _rhs(w, ns, src, rs, law, CS, U, W2, SAT, dst)
        if rk3:
            for q in range(n):
                SN[q] = S[q] + h / 6.0 * (F[q] + 4.0 * K2[q] + K3[q])
        else:
            for q in range(n):
                SN[q] = S[q] + h / 6.0 * (F[q] + 2.0 * K2[q] + 2.0 * K3[q] + K4[q])
        # x·0 is 0 for finite x and NaN otherwise: a lane's sum of them is 0 where its state is finite
        for q in range(w):
            FIN[q] = 0.0
        for i in range(ns):
            o = _row(i)
            for q in range(w):
                FIN[q] += SN[o + q] * 0.0
        for q in range(w):
            if not alive[q]:
                continue
            j = j0 + q
            if SAT[q] != 0.0:  # a rotor hit its limit inside the step
                _refined(j, q, ns, S, SN, R1, refs, law, t0 - refs.lag[j], h, cs, s, k1, snew, stages, tmp, e, u, w2, wk, rm, r1, rq)
                FIN[q] = 0.0
                for i in range(ns):
                    FIN[q] += SN[i * L + q] * 0.0
            dx = R1[0 * L + q] - SN[(X + 0) * L + q]
            dy = R1[5 * L + q] - SN[(X + 2) * L + q]
            dz = R1[10 * L + q] - SN[(X + 4) * L + q]
            phi, th = SN[(X + 6) * L + q], SN[(X + 8) * L + q]
            if (
                FIN[q] != 0.0
                or abs(th) > 1.45
                or (abs(phi) > 1.5 and math.cos(phi) * math.cos(th) <= 0.0)
                or dx * dx + dy * dy + dz * dz > err_bound * err_bound
            ):
                alive[q] = False
                out.acc[j, ACC_STOPPED] = step + 1
                for i in range(ns):  # it flies on harmlessly in its lane, from its start, unrecorded
                    SN[_row_of(i, ns) * L + q] = s0[j, i]
        S, SN = SN, S
        _record(step + 1, j0, w, S, R1, law, alive, U, W2, out)
        m = measurement_due(law, step, 1, n_macro)
        if m >= 0:  # recorded with the estimate before it, then x̂ corrected
            _measure(w, S, refs.noise, m, j0, law, RES, FIN)
    keep_alive(held)
