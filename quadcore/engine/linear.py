"""The linear loop: the thesis's hover model solved exactly, over blocks of drones.

With the hover feedforward the linear model's error dynamics are ė = A_cl e exactly, so the
errors advance by e_{k+1} = Φ e_k, Φ = exp(A_cl dt), and the state follows from the reference
and the error (eqs. 31–34 inverted). ``Steps.phi`` is block-diagonal by chain (``Steps.blocks``
lists each chain's rows, −1 padded). With drag the step is e_{k+1} = Φ e_k + Γ d_k, d_k the drag's
disturbance (D/m)(v_r − w) and the wind w held over the step (``ControllerDesign.air_step``);
with an estimator the rows ``ne0`` on hold the estimation error η = e − ê, which jumps at each
measurement as η⁺ = J η⁻ + (M K) v (``sensing.augmented_step``). The input, for the rotor
speeds, is the controller's own (``law.inputs``) on the errors it sees.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numba as nb
import numpy as np

from ..layout import (
    ACC_SATURATED,
    ACC_TILT,
    ACC_TILT_SAMPLE,
    ACC_TOP_W2,
    AIR,
    LANES,
    N_REF,
    N_WORK,
    P_DRAG,
    P_G,
    P_WMAX,
    REF_PSI,
    REF_X,
    REF_Y,
    REF_Z,
    W_E,
    W_W2,
)
from ..variant import DRAG, ESTIMATOR, FLAT, WIND
from .lanes import JIT, LEAF
from .law import inputs, rotor_command
from .leaves import Leaf, compile_beside
from .reference import REFERENCES, load_terms, term_rows
from .separation import MEASURES

L = LANES
EST_STATE = (0, 1, -1, -1, 2, 3, -1, -1, 4, 5, 10, 11)  # error row → the state it is the error of (−1: an angle, scaled by g)


class Steps(NamedTuple):
    """The exact step: Φ (ne, ne), Γ (ne, 6) (the drag's disturbance d of x, y, z, then the wind w
    of x, y, z), the chains' rows (4, ≤ 10) −1 padded, and an estimator's measurement jump J
    (12, 12) and noise gain M K (12, ny)."""

    phi: np.ndarray
    gam: np.ndarray
    blocks: np.ndarray
    jump: np.ndarray
    mgain: np.ndarray


@nb.njit(**JIT)
def fly(j0, j1, flags, co, c, st, e0, dt, n_samples, every, out, references):
    """The linear flight of drones j0 … j1 − 1 from their start errors ``e0`` (n, ne); ``references``
    is ``reference.REFERENCES`` (a first-class function: compiled once for both loops)."""
    K = co.freqs.shape[0]
    P = co.TT.shape[0]
    ne = e0.shape[1]
    estimating = (flags & ESTIMATOR) != 0
    ne0 = ne - 12 if estimating else ne
    g = c.CP[P_G]
    wmax2 = c.P[P_WMAX] * c.P[P_WMAX]
    drag = (flags & DRAG) != 0
    windy = (flags & WIND) != 0
    law_flags = flags & ~FLAT
    states, rotors, ests = out.state.shape[0] > 1, out.rotor.shape[0] > 1, out.est.shape[0] > 1 and estimating
    acc = out.acc
    TB = np.zeros(P * term_rows(K) * L)
    R = np.zeros(N_REF * L)
    RB = np.zeros(N_REF * L)
    WAKE = np.zeros(3 * L)
    E = np.zeros(ne * L)
    En = np.zeros(ne * L)
    # the scratch (``layout.W_*``): rows W_E the errors the controller sees (ê = e − η with an
    # estimator), then the integrals; the law's input and commanded ω²
    wk = np.zeros(N_WORK * L)
    Dst = np.zeros(6 * L)  # the disturbances of the step: d = (D/m)(v_r − w) per axis, then w
    ids = np.zeros(L, dtype=np.int64)
    top = np.zeros(L)
    sat = np.zeros(L)
    W2 = wk[W_W2 * L : (W_W2 + 4) * L]
    n_blocks = -(-(j1 - j0) // L)
    for blk in range(n_blocks):  # blocks of at most L drones, as even as may be
        b0 = j0 + blk * (j1 - j0) // n_blocks
        w = j0 + (blk + 1) * (j1 - j0) // n_blocks - b0
        load_terms(co.TT, b0, w, TB)
        for q in range(w):
            ids[q] = b0 + q
            top[q] = 0.0
            sat[q] = 0.0
            for i in range(ne):
                E[i * L + q] = e0[b0 + q, i]
        for k in range(n_samples):
            t = k * dt
            references(t, w, ids, TB, co.freqs, co.sched, co.act, co.wind, co.rate, WAKE, RB, R)
            for i in range(16):
                for q in range(w):
                    wk[(W_E + i) * L + q] = E[i * L + q] if i < ne0 else 0.0
            if estimating:
                for i in range(12):
                    for q in range(w):
                        wk[(W_E + i) * L + q] = E[i * L + q] - E[(ne0 + i) * L + q]
            inputs(w, law_flags, R, c.CP, c.G, wk)
            rotor_command(w, c.CP, wk)
            for q in range(w):
                j = b0 + q
                lo = min(min(W2[q], W2[L + q]), min(W2[2 * L + q], W2[3 * L + q]))
                hi = max(max(W2[q], W2[L + q]), max(W2[2 * L + q], W2[3 * L + q]))
                sat[q] += 1.0 if (lo < 0.0) | (hi > wmax2) else 0.0
                top[q] = max(top[q], hi)
                phi = (E[6 * L + q] - R[(REF_Y + 2) * L + q]) / g
                th = (R[(REF_X + 2) * L + q] - E[2 * L + q]) / g
                out.pos[k, j, 0] = R[REF_X * L + q] - E[0 * L + q]
                out.pos[k, j, 1] = R[REF_Y * L + q] - E[4 * L + q]
                out.pos[k, j, 2] = R[REF_Z * L + q] - E[8 * L + q]
                out.ref[k, j, 0] = R[REF_X * L + q]
                out.ref[k, j, 1] = R[REF_Y * L + q]
                out.ref[k, j, 2] = R[REF_Z * L + q]
                out.att[k, j, 0] = phi
                out.att[k, j, 1] = th
                out.att[k, j, 2] = R[REF_PSI * L + q] - E[10 * L + q]
                if rotors:
                    for i in range(4):  # the speeds the rotors can actually turn
                        out.rotor[k, j, i] = math.sqrt(min(max(W2[i * L + q], 0.0), wmax2))
                if states:
                    s = out.state[k, j]
                    s[0] = R[REF_X * L + q] - E[0 * L + q]
                    s[1] = R[(REF_X + 1) * L + q] - E[1 * L + q]
                    s[2] = R[REF_Y * L + q] - E[4 * L + q]
                    s[3] = R[(REF_Y + 1) * L + q] - E[5 * L + q]
                    s[4] = R[REF_Z * L + q] - E[8 * L + q]
                    s[5] = R[(REF_Z + 1) * L + q] - E[9 * L + q]
                    s[6] = phi
                    s[7] = (E[7 * L + q] - R[(REF_Y + 3) * L + q]) / g
                    s[8] = th
                    s[9] = (R[(REF_X + 3) * L + q] - E[3 * L + q]) / g
                    s[10] = R[REF_PSI * L + q] - E[10 * L + q]
                    s[11] = R[(REF_PSI + 1) * L + q] - E[11 * L + q]
                    if ests:  # x̂ = x + ε, ε from η = M ε (``sensing.error_map``)
                        x = out.est[k, j]
                        for i in (0, 1, 4, 5, 8, 9, 10, 11):
                            x[EST_STATE[i]] = s[EST_STATE[i]] + E[(ne0 + i) * L + q]
                        x[8] = s[8] + E[(ne0 + 2) * L + q] / g
                        x[9] = s[9] + E[(ne0 + 3) * L + q] / g
                        x[6] = s[6] - E[(ne0 + 6) * L + q] / g
                        x[7] = s[7] - E[(ne0 + 7) * L + q] / g
                # tilt = acos(cos φ cos θ) ≤ sqrt(φ² + θ²): exact only where it can be a new maximum
                if phi * phi + th * th > acc[j, ACC_TILT] * acc[j, ACC_TILT]:
                    tilt = math.acos(min(1.0, max(-1.0, math.cos(phi) * math.cos(th))))
                    if tilt > acc[j, ACC_TILT]:
                        acc[j, ACC_TILT] = tilt
                        acc[j, ACC_TILT_SAMPLE] = k
            if drag:
                for a in range(3):
                    d = c.P[P_DRAG + a]
                    for q in range(w):
                        wa = R[(AIR + a) * L + q] if windy else 0.0
                        Dst[a * L + q] = d * (R[(5 * a + 1) * L + q] - wa)
                        Dst[(3 + a) * L + q] = wa
            if estimating and k > 0 and k % every == 0:  # a measurement (recorded with the estimate before it)
                _measure_errors(w, E, ne0, st.jump, st.mgain, co.noise, k // every - 1, ids, En)
            _advance(w, E, En, st, drag, Dst)
            E, En = En, E
        for q in range(w):
            acc[b0 + q, ACC_TOP_W2] = top[q]
            acc[b0 + q, ACC_SATURATED] = sat[q]


@nb.njit(**LEAF)
def _advance(w, E, En, st, drag, Dst):
    """En = Φ E (+ Γ d with drag), chain block by chain block."""
    phi, gam, blocks = st.phi, st.gam, st.blocks
    for bl in range(4):
        for ri in range(blocks.shape[1]):
            r = blocks[bl, ri]
            if r < 0:
                break
            for q in range(w):
                En[r * L + q] = 0.0
            for ci in range(blocks.shape[1]):
                cc = blocks[bl, ci]
                if cc < 0:
                    break
                p = phi[r, cc]
                for q in range(w):
                    En[r * L + q] += p * E[cc * L + q]
            if drag and bl < 3:
                for col in range(bl, gam.shape[1], 3):  # d, and with an estimator the wind on η
                    gr = gam[r, col]
                    for q in range(w):
                        En[r * L + q] += gr * Dst[col * L + q]


@nb.njit(**LEAF)
def _measure_errors(w, E, ne0, J, MK, noise, m, ids, tmp):
    """η⁺ = J η⁻ + (M K) v for the estimation-error rows ne0 … ne0 + 11 of E, measurement m."""
    ny = MK.shape[1]
    for r in range(12):
        for q in range(w):
            a = 0.0
            for cc in range(12):
                a += J[r, cc] * E[(ne0 + cc) * L + q]
            for i in range(ny):
                a += MK[r, i] * noise[m, ids[q], i]
            tmp[r * L + q] = a
    for r in range(12):
        for q in range(w):
            E[(ne0 + r) * L + q] = tmp[r * L + q]


@functools.cache
def leaves() -> Leaf:
    """``REFERENCES``, for :func:`fly`. On a first start a helper process compiles them while this
    one compiles the loop; the flight's measures go to whichever is free first (``compile_beside``)."""
    compile_beside(here=(), helper=(REFERENCES,), shared=MEASURES)
    return REFERENCES
