"""The nonlinear loop: every nonlinear flight, over blocks of drones held as structure of arrays.

Fixed-step RK4 of the closed loop (``physics.rates``), or Kutta's third-order steps where an
estimator's measurements force steps much shorter than accuracy asks (the ``RK3`` flag). A macro
step of ``per_step`` samples is taken in ``n_sub`` steps of h = per_step·dt / n_sub; when
per_step > 1 the samples inside it come from cubic Hermite interpolation of the state (the same
order as RK4). Two paths are rare and taken lane by lane inside the block: a step in which a
rotor saturates (its right-hand side has a kink there) is redone for those lanes in ``REFINE``
pieces, and a drone that diverges (a non-finite state, tilt past 90°, |θ| near the Euler
singularity at 1.45 rad, or a position error over ``err_bound`` m) stops there: it flies on
harmlessly from its start, unrecorded.

Drones are independent unless the air couples them (downwash): :func:`fly` takes macro steps
``step0`` … ``step1`` − 1 of drones j0 … j1 − 1 block by block, or, for a run too large for a
block (``stepwise``), step by step over all its blocks, each step in the wakes of every drone as
the step before left them; it keeps each drone's state, first stage and liveness in ``Keep``
between the steps and calls.

The loop calls compiled pieces ("leaves") and nothing else compiled: the large ones (the
right-hand side, the references, a sample's record, the estimator's correction, the wakes in a
block) are handed to it as first-class functions (``LEAVES``, see ``leaves``), each compiled apart
from it; the small ones (the RK sums, the Hermite samples, a divergence's test) are linked in.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numba as nb
import numpy as np
from numba.core import types
from numba.extending import typeof_impl

from ..layout import (
    ACC_SATURATED,
    ACC_STOPPED,
    ACC_TILT,
    ACC_TILT_SAMPLE,
    ACC_TOP_W2,
    ESTIMATE,
    LANES,
    N_REF,
    N_STATE,
    N_WORK,
    P_DRAG,
    P_K,
    P_RADIUS,
    P_RHO,
    P_WMAX,
    PHI,
    PSI,
    REF_X,
    REF_Y,
    REF_Z,
    ROTORS,
    THETA,
    W_GE,
    W_SAT,
    W_W2,
    X,
    Y,
    Z,
)
from ..variant import DOWNWASH, ESTIMATOR, RK3, ROTOR_LAG
from .lanes import B1, F1, F2, F3, I1, INLINE, JIT, LEAF, I
from .law import FLAT_ERRORS, HOVER_ONLY, control
from .leaves import BARRIER_WAIT, External, Leaf, compile_beside
from .physics import RATES
from .reference import REFERENCES, load_terms
from .separation import MEASURES
from .wake import LANE_WAKES, RECEIVE, thrust

L = LANES
REFINE = 8  # RK4 pieces a step is split into where a rotor saturates inside it


class Course(NamedTuple):
    """What the drones fly through: their terms (``reference.lane_terms`` (P, rows, n)), the terms'
    frequencies (K,) rad/s and a plan's blends ``sched`` (P − 1, 2) s, which harmonics each phase has
    (``reference.active``); the wind (n_w, n, 3) m/s at
    ``rate`` Hz (one sample: still air); an estimator's measurement noise (n_m, n, ny); the wakes
    each drone stands in over the step (``engine.wake``), held over a call of one step."""

    TT: np.ndarray
    freqs: np.ndarray
    sched: np.ndarray
    act: np.ndarray
    wind: np.ndarray
    rate: float
    noise: np.ndarray
    wake: np.ndarray  # (n, 3) the air of the wakes each drone stands in this step (downwash), else (1, 3)


class Out(NamedTuple):
    """What the loop fills: pos, ref, att (n_t, n, 3); state (n_t, n, 12), rotor (n_t, n, 4) and est
    (n_t, n, 12), or (1, 1, ·) when not recorded; acc (n, N_ACC) per drone (``layout.ACC_*``); wake
    (n_t, n) the speed of the wakes each drone stands in (m/s), or (1, 1) without downwash."""

    pos: np.ndarray
    ref: np.ndarray
    att: np.ndarray
    state: np.ndarray
    rotor: np.ndarray
    est: np.ndarray
    acc: np.ndarray
    wake: np.ndarray


class Keep(NamedTuple):
    """Each drone's state S (N_STATE, n) and its rate F there (the next step's first stage) and
    whether it still flies (``alive`` (n,) 1.0 or 0.0), between calls of :func:`fly`; a stepwise
    coupled flight's sources ``at`` (2, ``wake.AT_ROWS``, n): each drone's position, its rotors'
    thrust (N, the source of its wake) and liveness at the start of step s in ``at[s % 2]`` (two,
    so that a call may read every drone's while another writes its own next ones), else
    (2, ``wake.AT_ROWS``, 1)."""

    S: np.ndarray
    F: np.ndarray
    alive: np.ndarray
    at: np.ndarray


@nb.njit(**LEAF)
def step_input(w, segs, a, S, X, OUT):
    """OUT = S + a X, the state's rows (``segs``: (start, stop) ranges) of lanes 0 … w − 1 (an RK
    stage's input: S + h/2 F, …)."""
    for g in range(segs.shape[0]):
        for i in range(segs[g, 0], segs[g, 1]):
            o = max(i, 0) * L  # (≥ 0, which numba's indexing cannot see of a row read at run time)
            for q in range(w):
                OUT[o + q] = S[o + q] + a * X[o + q]


@nb.njit(**LEAF)
def rk4_step(w, segs, h, S, F, K2, K3, K4, OUT):
    """RK4's step OUT = S + h/6 (F + 2 K2 + 2 K3 + K4)."""
    for g in range(segs.shape[0]):
        for i in range(segs[g, 0], segs[g, 1]):
            o = max(i, 0) * L
            for q in range(w):
                OUT[o + q] = S[o + q] + h / 6.0 * (F[o + q] + 2.0 * K2[o + q] + 2.0 * K3[o + q] + K4[o + q])


@nb.njit(**LEAF)
def kutta_stage(w, segs, h, S, F, K2, OUT):
    """Kutta's third stage's input OUT = S + h (2 K2 − F)."""
    for g in range(segs.shape[0]):
        for i in range(segs[g, 0], segs[g, 1]):
            o = max(i, 0) * L
            for q in range(w):
                OUT[o + q] = S[o + q] + h * (2.0 * K2[o + q] - F[o + q])


@nb.njit(**LEAF)
def kutta_step(w, segs, h, S, F, K2, K3, OUT):
    """Kutta's third-order step OUT = S + h/6 (F + 4 K2 + K3)."""
    for g in range(segs.shape[0]):
        for i in range(segs[g, 0], segs[g, 1]):
            o = max(i, 0) * L
            for q in range(w):
                OUT[o + q] = S[o + q] + h / 6.0 * (F[o + q] + 4.0 * K2[o + q] + K3[o + q])


@nb.njit(**LEAF)
def hermite(w, segs, th, H, SA, FA, S, F, OUT):
    """The cubic Hermite interpolant at θ ∈ (0, 1) of a macro step of H s from (SA, FA) to (S, F)
    (θ = 0: a copy of SA)."""
    h00 = (1.0 + 2.0 * th) * (1.0 - th) * (1.0 - th)
    h10 = th * (1.0 - th) * (1.0 - th)
    h01 = th * th * (3.0 - 2.0 * th)
    h11 = th * th * (th - 1.0)
    for g in range(segs.shape[0]):
        for i in range(segs[g, 0], segs[g, 1]):
            o = max(i, 0) * L
            if th == 0.0:
                for q in range(w):
                    OUT[o + q] = SA[o + q]
            else:
                for q in range(w):
                    OUT[o + q] = h00 * SA[o + q] + H * h10 * FA[o + q] + h01 * S[o + q] + H * h11 * F[o + q]


@nb.njit(**INLINE)
def rk_step(lv, w, segs, flags, h, S, F, RM, R1, P, CP, G, wk, K2, K3, K4, TMP, SN):
    """One step of h s from the state ``S`` with first stage ``F`` into ``SN``, the references at its
    middle and end in ``RM`` and ``R1``: RK4, or with the RK3 flag Kutta's third-order step (k2 at
    the middle from S + h/2 k1, k3 at the end from S + h (2 k2 − k1), S + h/6 (k1 + 4 k2 + k3))."""
    step_input(w, segs, 0.5 * h, S, F, TMP)
    lv.rates(w, flags, TMP, RM, P, CP, G, wk, K2, lv.flat)
    if flags & RK3:
        kutta_stage(w, segs, h, S, F, K2, TMP)
        lv.rates(w, flags, TMP, R1, P, CP, G, wk, K3, lv.flat)
        kutta_step(w, segs, h, S, F, K2, K3, SN)
    else:
        step_input(w, segs, 0.5 * h, S, K2, TMP)
        lv.rates(w, flags, TMP, RM, P, CP, G, wk, K3, lv.flat)
        step_input(w, segs, h, S, K3, TMP)
        lv.rates(w, flags, TMP, R1, P, CP, G, wk, K4, lv.flat)
        rk4_step(w, segs, h, S, F, K2, K3, K4, SN)


@nb.njit(**LEAF)
def sample(k, w, flags, S, R, alive, ids, P, CP, G, WK, WAKE, out, flat):
    """Sample k of the live lanes: the controller's command at this state (``law.control``), the
    outputs and the per-drone accumulators (the command's saturation and largest ω², the largest tilt)."""
    control(w, flags, S, R, CP, G, WK, flat)
    W2 = W_W2 * L
    acc = out.acc
    wmax2 = P[P_WMAX] * P[P_WMAX]
    states, rotors, ests, wakes = out.state.shape[0] > 1, out.rotor.shape[0] > 1, out.est.shape[0] > 1, out.wake.shape[0] > 1
    lag = (flags & ROTOR_LAG) != 0
    for q in range(w):
        if not alive[q]:
            continue
        j = ids[q]
        if wakes:
            out.wake[k, j] = math.sqrt(WAKE[q] ** 2 + WAKE[L + q] ** 2 + WAKE[2 * L + q] ** 2)
        sat = False
        top = 0.0
        for i in range(4):
            v = WK[W2 + i * L + q]
            if v < 0.0 or v > wmax2:
                sat = True
            if v > top:
                top = v
        if sat:
            acc[j, ACC_SATURATED] += 1.0
        if top > acc[j, ACC_TOP_W2]:
            acc[j, ACC_TOP_W2] = top
        for c, (r, s) in enumerate(((REF_X, X), (REF_Y, Y), (REF_Z, Z))):
            out.ref[k, j, c] = R[r * L + q]
            out.pos[k, j, c] = S[s * L + q]
        phi, th = S[PHI * L + q], S[THETA * L + q]
        out.att[k, j, 0] = phi
        out.att[k, j, 1] = th
        out.att[k, j, 2] = S[PSI * L + q]
        if states:
            for i in range(12):
                out.state[k, j, i] = S[i * L + q]
        if rotors:
            for i in range(4):  # the speeds the rotors turn at
                out.rotor[k, j, i] = S[(ROTORS + i) * L + q] if lag else math.sqrt(min(max(WK[W2 + i * L + q], 0.0), wmax2))
        if ests:
            for i in range(12):
                out.est[k, j, i] = S[(ESTIMATE + i) * L + q]
        # tilt = acos(cos φ cos θ) ≤ sqrt(φ² + θ²) (spherical Pythagoras): only then can it be a new max
        if phi * phi + th * th > acc[j, ACC_TILT] * acc[j, ACC_TILT]:
            tilt = math.acos(min(1.0, max(-1.0, math.cos(phi) * math.cos(th))))
            if tilt > acc[j, ACC_TILT]:
                acc[j, ACC_TILT] = tilt
                acc[j, ACC_TILT_SAMPLE] = k


@nb.njit(**LEAF)
def measure(w, S, noise, m, j0, K, idx, RES):
    """The estimator's correction at measurement m: x̂ += K (C x + v − C x̂) for each lane, drones
    j0 … j0 + w − 1 (``RES`` (ny rows) scratch). K is sparse (each output corrects its own chain):
    its zeros are skipped."""
    ny = idx.shape[0]
    v = noise[max(m, 0)]  # (n, ny): this measurement's noise
    j0 = max(j0, 0)  # (≥ 0, which numba's indexing cannot see: it would wrap each lane's index)
    for r in range(ny):
        a, e, o = max(idx[r], 0) * L, (ESTIMATE + max(idx[r], 0)) * L, r * L
        for q in range(w):
            RES[o + q] = S[a + q] + v[j0 + q, r] - S[e + q]
    for r in range(ny):
        for i in range(12):
            k = K[i, r]
            if k != 0.0:
                o, res = (ESTIMATE + i) * L, r * L
                for q in range(w):
                    S[o + q] += k * RES[res + q]


@nb.njit(**LEAF)
def diverged(w, segs, step_sample, alive, ids, R1, s0, err_bound, SN, FIN, acc):
    """Stop the lanes whose new state ``SN`` diverged: non-finite, |θ| > 1.45, tilt past 90° (needs
    |φ| > 1.5 once |θ| ≤ 1.45), or farther than ``err_bound`` from the reference ``R1``."""
    for q in range(w):
        FIN[q] = 0.0
    for g in range(segs.shape[0]):  # x·0 is 0 for finite x and NaN otherwise
        for i in range(segs[g, 0], segs[g, 1]):
            o = max(i, 0) * L
            for q in range(w):
                FIN[q] += SN[o + q] * 0.0
    for q in range(w):
        if not alive[q]:
            continue
        dx = R1[REF_X * L + q] - SN[X * L + q]
        dy = R1[REF_Y * L + q] - SN[Y * L + q]
        dz = R1[REF_Z * L + q] - SN[Z * L + q]
        phi, th = SN[PHI * L + q], SN[THETA * L + q]
        if (FIN[q] != 0.0 or abs(th) > 1.45 or (abs(phi) > 1.5 and math.cos(phi) * math.cos(th) <= 0.0)
                or dx * dx + dy * dy + dz * dz > err_bound * err_bound):  # fmt: skip
            alive[q] = False
            j = ids[q]
            acc[j, ACC_STOPPED] = step_sample
            for i in range(N_STATE):  # it flies on harmlessly from its start, unrecorded
                SN[i * L + q] = s0[j, i] if i < 12 else 0.0


@nb.njit(**LEAF)
def lanes_copy(src, qs, dst, qd, rows):
    """Rows 0 … rows − 1 of lane qs of ``src`` into lane qd of ``dst``."""
    for i in range(rows):
        dst[i * L + qd] = src[i * L + qs]


@nb.njit(**JIT)
def fly(j0, j1, step0, step1, flags, segs, run, stepwise, co, c, s0, keep, dt, per_step, n_sub, n_samples, every, err_bound, out,
        order, barrier, lv):
    """Macro steps step0 … step1 − 1 of drones j0 … j1 − 1, block by block (see the module's text),
    integrating the state rows ``segs`` ((start, stop) ranges, ``Variant.segments``), calling the
    leaves ``lv`` (:func:`leaves`). At step 0 the drones start from ``s0`` (n, 12); ``keep`` holds
    their state between calls.

    Downwash (flag ``DOWNWASH``) couples the drones of a run (``run`` drones, runs in turn): each
    block holds whole runs and each step starts in the wakes of its lanes (``wake.lane_wakes``); or,
    ``stepwise`` (a run too large for a block), all of this call's drones take each step before any
    takes the next, each step in the wakes ``lv.receive`` (``wake.receive``) makes in ``co.wake``
    from every drone's sources ``keep.at`` (correcting ``keep.F`` for them as ``wake.lane_wakes``
    does; ``order``: this call's drones by cell, kept from step to step). Threads flying the other
    drones of the same runs at once meet after each step at ``barrier`` (``leaves.Barrier``'s
    address, called through ``lv.sync``; 0: this call flies every drone)."""
    # the arrays the loop reads, taken out of their groups once (each use of a group's member counts
    # a reference to it: atomic operations on counts the other threads' flights share); the small
    # constants copied into this call's own memory
    TT, freqs, sched, act, wind, rate, noise = co.TT, co.freqs.copy(), co.sched.copy(), co.act.copy(), co.wind, co.rate, co.noise
    P, CP, G, Kest, idx = c.P.copy(), c.CP.copy(), c.G.copy(), c.K.copy(), c.idx.copy()
    acc = out.acc
    ny = idx.shape[0]
    rows = TT.shape[0] * TT.shape[1]
    n = N_STATE * L
    # the block's arrays, and those of the sub-block of its lanes whose saturated steps are refined ("_b")
    ids, ids_b = np.zeros(L, dtype=np.int64), np.zeros(L, dtype=np.int64)
    alive = np.zeros(L, dtype=np.bool_)
    S, SN, F, K2, K3, K4, TMP, SA, FA, SI = (np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n),
                                              np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))  # fmt: skip
    S_b, SN_b, F_b = np.zeros(n), np.zeros(n), np.zeros(n)
    RM, R1, RQ, RB = np.zeros(N_REF * L), np.zeros(N_REF * L), np.zeros(N_REF * L), np.zeros(N_REF * L)
    RM_b, R1_b = np.zeros(N_REF * L), np.zeros(N_REF * L)
    TB, TB_b = np.zeros(rows * L), np.zeros(rows * L)
    WAKE, WAKE_b = np.zeros(3 * L), np.zeros(3 * L)
    FIN, RES = np.zeros(L), np.zeros(max(ny, 1) * L)
    wk = np.zeros(N_WORK * L)  # the scratch rows (``layout.W_*``)
    for q in range(L):
        wk[W_GE * L + q] = 1.0
    W2, SAT = wk[W_W2 * L : (W_W2 + 4) * L], wk[W_SAT * L : (W_SAT + 1) * L]
    H = dt * per_step
    h = H / n_sub
    n_macro = (n_samples - 1 + per_step - 1) // per_step
    coupled = (flags & DOWNWASH) != 0 and not stepwise
    unit = run if coupled else 1  # blocks of whole runs where the loop couples a run's drones
    units = (j1 - j0) // unit
    n_blocks = -(-units // (L // unit))
    # stepwise: the sources at the start (step0, step0), then each step (s, s + 1) in the wakes of
    # every drone as the step before left them, the threads meeting at ``barrier`` after each
    phases = step1 - step0 + 1 if stepwise else 1
    for ph in range(phases):
        a0, a1 = (max(step0, step0 + ph - 1), step0 + ph) if stepwise else (step0, step1)
        if stepwise and ph > 0:  # the wakes at drones j0 … j1 − 1, from every drone at the step's start
            lv.receive(keep.at[a0 % 2], run, j0, j1, P[P_RADIUS], P[P_RHO], order, co.wake, keep.F, P[P_DRAG + 2])
        for blk in range(n_blocks):  # blocks of at most L drones, as even as may be
            b0 = j0 + blk * units // n_blocks * unit
            w = j0 + (blk + 1) * units // n_blocks * unit - b0
            for q in range(w):
                ids[q] = b0 + q
                if flags & DOWNWASH and stepwise:
                    for c in range(3):
                        WAKE[c * L + q] = co.wake[b0 + q, c]
            load_terms(TT, b0, w, TB)
            if a0 == 0:  # sample 0: the integrals zero, the estimate the true state, the rotors at their first command
                for q in range(w):
                    alive[q] = True
                    for i in range(N_STATE):
                        S[i * L + q] = s0[b0 + q, i] if i < 12 else 0.0
                    if flags & ESTIMATOR:
                        for i in range(12):
                            S[(ESTIMATE + i) * L + q] = S[i * L + q]
                lv.references(0.0, w, ids, TB, freqs, sched, act, wind, rate, WAKE, RB, R1)
                lv.rates(w, flags, S, R1, P, CP, G, wk, F, lv.flat)  # (its command sets the rotors' start)
                if flags & ROTOR_LAG:
                    wmax2 = P[P_WMAX] * P[P_WMAX]
                    for i in range(4):
                        for q in range(w):
                            S[(ROTORS + i) * L + q] = math.sqrt(min(max(W2[i * L + q], 0.0), wmax2))
                lv.rates(w, flags, S, R1, P, CP, G, wk, F, lv.flat)
                if coupled:  # the first step's wakes, from the drones' start
                    lv.lane_wakes(w, run, alive, S, P, wk, WAKE, F)
                lv.sample(np.int64(0), w, flags, S, R1, alive, ids, P, CP, G, wk, WAKE, out, lv.flat)
            else:
                for q in range(w):
                    alive[q] = keep.alive[b0 + q] != 0.0
                for g in range(segs.shape[0]):  # (the other rows stay 0, as they are in a flight)
                    for i in range(segs[g, 0], segs[g, 1]):
                        for q in range(w):
                            S[i * L + q] = keep.S[i, b0 + q]
                            F[i * L + q] = keep.F[i, b0 + q]
            for step in range(a0, a1):
                t0 = step * H
                if coupled and step > 0:  # the step in the wakes of the drones as they are
                    lv.lane_wakes(w, run, alive, S, P, wk, WAKE, F)
                k_end = (step + 1) * per_step  # the sample at the step's end (none after the last step: nothing flies on)
                m = k_end // every - 1 if flags & ESTIMATOR and step + 1 < n_macro and k_end % every == 0 else -1
                if per_step > 1:  # the Hermite interpolation's start
                    hermite(w, segs, 0.0, H, S, F, S, F, SA)
                    hermite(w, segs, 0.0, H, F, F, F, F, FA)
                for sq in range(n_sub):
                    ts = t0 + sq * h
                    lv.references(ts + 0.5 * h, w, ids, TB, freqs, sched, act, wind, rate, WAKE, RB, RM)
                    lv.references(ts + h, w, ids, TB, freqs, sched, act, wind, rate, WAKE, RB, R1)
                    for q in range(w):
                        SAT[q] = 0.0
                    rk_step(lv, w, segs, flags, h, S, F, RM, R1, P, CP, G, wk, K2, K3, K4, TMP, SN)
                    # the lanes whose rotors saturated inside the step (the right-hand side has a kink
                    # there) again in REFINE pieces of h/REFINE, each from its own first stage
                    m_b = np.int64(0)  # (not the literal 0: numba would compile the calls given it for that constant)
                    for q in range(w):
                        FIN[q] = 1.0 if alive[q] and SAT[q] != 0.0 else 0.0
                        if FIN[q] != 0.0:
                            ids_b[m_b] = ids[q]
                            lanes_copy(S, q, S_b, m_b, np.int64(N_STATE))
                            lanes_copy(TB, q, TB_b, m_b, rows)
                            lanes_copy(WAKE, q, WAKE_b, m_b, np.int64(3))
                            m_b += 1
                    if m_b > 0:
                        hr = h / REFINE
                        for piece in range(REFINE):
                            tr = ts + piece * hr
                            lv.references(tr, m_b, ids_b, TB_b, freqs, sched, act, wind, rate, WAKE_b, RB, R1_b)
                            lv.rates(m_b, flags, S_b, R1_b, P, CP, G, wk, F_b, lv.flat)
                            lv.references(tr + 0.5 * hr, m_b, ids_b, TB_b, freqs, sched, act, wind, rate, WAKE_b, RB, RM_b)
                            lv.references(tr + hr, m_b, ids_b, TB_b, freqs, sched, act, wind, rate, WAKE_b, RB, R1_b)
                            rk_step(lv, m_b, segs, flags, hr, S_b, F_b, RM_b, R1_b, P, CP, G, wk, K2, K3, K4, TMP, SN_b)
                            S_b, SN_b = SN_b, S_b
                        m_b = np.int64(0)
                        for q in range(w):  # the refined lanes' ends
                            if FIN[q] != 0.0:
                                lanes_copy(S_b, m_b, SN, q, np.int64(N_STATE))
                                m_b += 1
                    diverged(w, segs, step * per_step + 1, alive, ids, R1, s0, err_bound, SN, FIN, acc)
                    S, SN = SN, S
                    if sq < n_sub - 1 or per_step > 1 or m < 0:
                        lv.rates(w, flags, S, R1, P, CP, G, wk, F, lv.flat)
                for qq in range(1, per_step + 1):
                    k = step * per_step + qq
                    if k >= n_samples:
                        break
                    if qq == per_step:  # the step's end: its state and reference as they are
                        lv.sample(k, w, flags, S, R1, alive, ids, P, CP, G, wk, WAKE, out, lv.flat)
                    else:
                        hermite(w, segs, qq / per_step, H, SA, FA, S, F, SI)
                        lv.references(k * dt, w, ids, TB, freqs, sched, act, wind, rate, WAKE, RB, RQ)
                        lv.sample(k, w, flags, SI, RQ, alive, ids, P, CP, G, wk, WAKE, out, lv.flat)
                if m >= 0:  # recorded with the estimate before it, then x̂ corrected
                    lv.measure(w, S, noise, m, b0, Kest, idx, RES)
                    lv.rates(w, flags, S, R1, P, CP, G, wk, F, lv.flat)
            for g in range(segs.shape[0]):  # the integrated rows (``segs``)
                for i in range(segs[g, 0], segs[g, 1]):
                    for q in range(w):
                        keep.S[i, b0 + q] = S[i * L + q]
                        keep.F[i, b0 + q] = F[i * L + q]
            for q in range(w):
                keep.alive[b0 + q] = 1.0 if alive[q] else 0.0
            if flags & DOWNWASH and stepwise:  # the next step's sources
                at, kt = keep.at[a1 % 2], P[P_K]
                for q in range(w):
                    j = b0 + q
                    at[0, j], at[1, j], at[2, j] = S[X * L + q], S[Y * L + q], S[Z * L + q]
                    at[3, j] = thrust(kt, wk, q)  # (at the end: the last right-hand side's ω²)
                    at[4, j] = keep.alive[j]
        if barrier != 0:  # (every thread's sources written before any reads them)
            lv.sync(barrier)


SAMPLE = Leaf(sample, types.void(I, I, I, F1, F1, B1, I1, F1, F1, F1, F1, F1, types.NamedTuple([F3] * 6 + [F2, F2], Out), FLAT_ERRORS.type))
MEASURE = Leaf(measure, types.void(I, F1, F3, I, I, F2, I1, F1))


@nb.njit(**LEAF)
def _not_stepwise(at, group, j0, j1, rotor_radius, air_density, order, out, F, drag_z):
    """``Leaves.receive`` of a flight not stepped together (never called)."""


@nb.njit(**LEAF)
def _no_barrier(address):
    """``Leaves.sync`` where the C library has no barriers (never called: such flights fly in one thread)."""
    return np.int32(0)


@nb.njit(**LEAF)
def _no_estimator(w, S, noise, m, j0, K, idx, RES):
    """``Leaves.measure`` of a flight without an estimator (never called)."""


@nb.njit(**LEAF)
def _not_coupled(w, group, alive, S, P, WK, WAKE, F):
    """``Leaves.lane_wakes`` of a flight whose drones meet no wakes in the loop (never called)."""


NOT_STEPWISE = Leaf(_not_stepwise, RECEIVE.sig)
NO_ESTIMATOR = Leaf(_no_estimator, MEASURE.sig)
NOT_COUPLED = Leaf(_not_coupled, LANE_WAKES.sig)
SYNC: Leaf | External = BARRIER_WAIT if BARRIER_WAIT is not None else Leaf(_no_barrier, types.int32(types.intp))


class Leaves(NamedTuple):
    """The loop's large compiled pieces, handed to :func:`fly` as first-class functions
    (``leaves.Leaf``): each compiled on its own, not linked into the loop; and the C library's
    barrier (``leaves.BARRIER_WAIT``) for the threads of a stepwise flight."""

    rates: Leaf
    references: Leaf
    sample: Leaf
    measure: Leaf  # the estimator's correction (``MEASURE``) for a flight with one, else ``NO_ESTIMATOR`` (the same type: one loop)
    lane_wakes: Leaf  # ``wake.LANE_WAKES`` for a flight coupled in the loop, else ``NOT_COUPLED``
    receive: Leaf  # ``wake.RECEIVE`` for a stepwise flight, else ``NOT_STEPWISE``
    sync: Leaf | External
    flat: Leaf  # ``law.FLAT_ERRORS`` for a flight with flat feedforward, else ``law.HOVER_ONLY``


BY_COMPILE_TIME = (MEASURES[0], FLAT_ERRORS, SAMPLE, MEASURE, LANE_WAKES, MEASURES[1])
"""The leaves either process may compile on a first start (``leaves.compile_beside``'s ``shared``), the
longest to compile first: the closest pair, flat feedforward's errors, a sample's record, the
estimator's correction, the wakes in a block, the tracking errors (about 1.4, 1.0, 0.9, 0.5, 0.4 and
0.1 s on the 2-core machine). Each process takes the next one it is free for, so a long one left
last would keep the other waiting (1.6 s at the end of the designer's first design, seen so)."""
LEAVES = Leaves(RATES, REFERENCES, SAMPLE, NO_ESTIMATOR, NOT_COUPLED, NOT_STEPWISE, SYNC, HOVER_ONLY)
_LEAVES_TYPE = types.NamedTuple([leaf.type for leaf in LEAVES], Leaves)


@typeof_impl.register(Leaves)
def _typeof_leaves(val: Leaves, c: object) -> types.NamedTuple:
    return _LEAVES_TYPE  # (numba's typeof of a tuple builds its type anew at every call of the loop)


@functools.cache
def leaves(flat: bool = False, estimator: bool = False, coupled: bool = False) -> Leaves:
    """``LEAVES``, for :func:`fly`, with the leaves of the options the flight has: flat
    feedforward's errors (``law.FLAT_ERRORS``, ``flat``), the estimator's correction
    (``MEASURE``, ``estimator``) and the wakes in a block (``wake.LANE_WAKES``, ``coupled``: a
    flight with downwash stepped in the loop); each option it does not have gets its stand-in (no
    body), so that a flight compiles only what it can call. On a first start a helper process
    compiles the right-hand side and the references while this one compiles the stand-ins and the
    loop; a sample's record, the options' own leaves and the flight's measures go to whichever of
    the two is free first, the longest first (``BY_COMPILE_TIME``; ``leaves.compile_beside``: the
    helper is sometimes the faster by 3 s, sometimes the slower by 2)."""
    chosen = LEAVES._replace(flat=FLAT_ERRORS if flat else HOVER_ONLY, measure=MEASURE if estimator else NO_ESTIMATOR,
                             lane_wakes=LANE_WAKES if coupled else NOT_COUPLED)  # fmt: skip
    own = tuple(leaf for leaf in (FLAT_ERRORS, MEASURE, LANE_WAKES) if leaf in chosen)
    here = tuple(leaf for leaf in (chosen.flat, chosen.measure, chosen.lane_wakes, NOT_STEPWISE) if leaf not in own)
    needed = (SAMPLE, *own, *MEASURES)
    shared = tuple(leaf for leaf in BY_COMPILE_TIME if leaf in needed)
    compile_beside(here=here, helper=(RATES, REFERENCES), shared=shared)
    return chosen


@functools.cache
def stepwise_leaves(flat: bool = False, estimator: bool = False) -> Leaves:
    """:func:`leaves` with the wakes between the steps of a stepwise flight (``wake.RECEIVE``)."""
    RECEIVE.compile()
    return leaves(flat, estimator)._replace(receive=RECEIVE)
