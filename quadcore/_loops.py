"""Compiled flight loops (numba): the linear and nonlinear simulators and the separation sweep.

Time runs in the outer loop and drones in the inner one, so each sample's outputs are written
contiguously; drones are independent (each flies its own reference with the same controller),
so no Python runs per drone or per step. Layouts as in ``_kernels``.

``simulate`` hands chunks of drones to a pool of Python threads (the loops release Python's
lock): numba's own parallel loops over them compiled for 5-12 s on a first large flight.

The loops take their arrays grouped (``_kernels.Refs``, ``Law``, ``Outputs``); ``out.acc``
(n_drones, N_ACC) collects per drone the columns ``ACC_*`` named in ``_kernels``.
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
    closed_loop_rhs,
    control_input,
    integral_rows,
    keep_alive,
    law_inputs,
    measure,
    planned_reference,
    reference_of,
    rotor_command,
    uncounted,
    uncounted_each,
    wind_into,
)


@nb.njit(**INLINE)
def _record(k, j, s, ref, law, e, u, w2, wk, out):
    """Write sample k of drone j (state ``s``, reference ``ref``) and update its accumulators."""
    control_input(s, ref, law, e, u, wk)
    rotor_command(u, law.cphys, law.mix_inv, w2)
    acc = out.acc
    wmax2 = law.phys[6] * law.phys[6]
    sat = False
    top = 0.0
    for i in range(4):
        if w2[i] < 0.0 or w2[i] > wmax2:
            sat = True
        if w2[i] > top:
            top = w2[i]
    if sat:
        acc[j, ACC_SATURATED] += 1.0
    if top > acc[j, ACC_TOP_W2]:
        acc[j, ACC_TOP_W2] = top
    for c in range(3):
        out.ref[k, j, c] = ref[c, 0]
    out.pos[k, j, 0] = s[0]
    out.pos[k, j, 1] = s[2]
    out.pos[k, j, 2] = s[4]
    out.att[k, j, 0] = s[6]
    out.att[k, j, 1] = s[8]
    out.att[k, j, 2] = s[10]
    if out.state.shape[0] > 1:
        for i in range(12):
            out.state[k, j, i] = s[i]
    if out.rotor.shape[0] > 1:
        for i in range(4):  # the speeds the rotors can actually turn
            out.rotor[k, j, i] = math.sqrt(min(max(w2[i], 0.0), wmax2))
    if out.est.shape[0] > 1:
        o = s.shape[0] - 12
        for i in range(12):
            out.est[k, j, i] = s[o + i]
    # tilt = acos(cos φ cos θ) ≤ sqrt(φ² + θ²) (spherical Pythagoras): only then can it be a new max
    r2 = s[6] * s[6] + s[8] * s[8]
    if r2 > acc[j, ACC_TILT] * acc[j, ACC_TILT]:
        tilt = math.acos(min(1.0, max(-1.0, math.cos(s[6]) * math.cos(s[8]))))
        if tilt > acc[j, ACC_TILT]:
            acc[j, ACC_TILT] = tilt
            acc[j, ACC_TILT_SAMPLE] = k


@nb.njit(**JIT)
def _reset(acc, j0, j1):
    for j in range(j0, j1):
        acc[j, ACC_TILT] = 0.0
        acc[j, ACC_TILT_SAMPLE] = 0.0
        acc[j, ACC_TOP_W2] = 0.0
        acc[j, ACC_SATURATED] = 0.0
        acc[j, ACC_STOPPED] = -1.0


@nb.njit(**JIT)
def _rhs_call(s, ref, law, e, u, w2, wk, ds):
    """The closed loop's right-hand side, one compiled copy called from every site (the RK4 stages,
    a drone's start, a refined step, the next step's first stage, a measurement): inlined into the
    RK4 stage as well it cost a first flight 5 s of compiling (fig09 12.2-12.5 s against 17.2-17.3 s)
    for no measurable speed (fig14 21.9-22.7 ms of CPU against 21.9-23.8 ms)."""
    return closed_loop_rhs(s, ref, law, e, u, w2, wk, ds)


@nb.njit(**INLINE)
def _measured(m, s, refs, law, j, ref, e, u, w2, wk, res, k2, F):
    """Measurement m of drone j at the end of a step (state ``s``, reference ``ref`` there):
    correct its estimate in ``s`` (``measure``) and set F[j], the next step's first stage, from
    the corrected state. Inlined (an estimator's loops only): as a call it passed its 32 arrays
    and numba counted each of them on every measurement (11 % of a 100 Hz Kalman flight, perf)."""
    measure(s, refs.noise, m, j, law, res)
    _rhs_call(s, ref, law, e, u, w2, wk, k2)
    for i in range(s.shape[0]):
        F[j, i] = k2[i]


def measurement_due(law, step, per_step, n_macro):  # pragma: no cover - compiled via its overload
    """The index of the measurement at the end of macro step ``step`` (−1: none; always −1 without an estimator)."""
    raise NotImplementedError


@overload(measurement_due, inline="always")
def _measurement_due(law, step, per_step, n_macro):
    if not _on(law.types[law.fields.index("est")]):
        return lambda law, step, per_step, n_macro: -1

    def due(law, step, per_step, n_macro):
        k = (step + 1) * per_step  # the sample at the step's end (none after the last step: nothing flies on)
        return k // law.est_every - 1 if step + 1 < n_macro and k % law.est_every == 0 else -1

    return due


def measured_if_on(m, s, refs, law, j, ref, e, u, w2, wk, res, k2, F):  # pragma: no cover - compiled via its overload
    """:func:`_measured` when ``m`` ≥ 0 with an estimator; no code without one (the default loop
    does not even compile the call)."""
    raise NotImplementedError


@overload(measured_if_on, inline="always")
def _measured_if_on(m, s, refs, law, j, ref, e, u, w2, wk, res, k2, F):
    if not _on(law.types[law.fields.index("est")]):
        return lambda m, s, refs, law, j, ref, e, u, w2, wk, res, k2, F: None

    def on(m, s, refs, law, j, ref, e, u, w2, wk, res, k2, F):
        if m >= 0:
            _measured(m, s, refs, law, j, ref, e, u, w2, wk, res, k2, F)

    return on


REFINE = 8  # RK4 pieces a step is split into when a rotor saturates inside it


@nb.njit(**INLINE)
def _ref(refs, j, tau, cs, ref):
    """Drone j's reference at τ, and in ``ref[8]`` the wind it meets then (at t = τ + lag)."""
    reference_of(refs, j, tau, cs, ref)
    wind_into(refs, j, tau + refs.lag[j], ref)
    return ref


def rk3_on(law):  # pragma: no cover - compiled via its overload
    """True where an estimator's loop takes third-order steps (``law.est`` holds 3); always False
    without an estimator (the default loop compiles no test)."""
    raise NotImplementedError


@overload(rk3_on, inline="always")
def _rk3_on(law):
    if not _on(law.types[law.fields.index("est")]):
        return lambda law: False
    return lambda law: law.est[0, 0] == 3.0


@nb.njit(**INLINE)
def _rk4(h, s, k1, law, rm, r1, e, u, w2, wk, stages, tmp, out):
    """One RK4 step of the closed loop from (τ, s) with first stage k1 = f(τ, s) into ``out``, the
    references at τ + h/2 and τ + h in ``rm`` and ``r1``; stages 2-4 go to ``stages`` (3, n_state)
    from one call site of the right-hand side. Returns True if any stage saturated. Where
    ``rk3_on``, Kutta's third-order step instead: k2 at τ + h/2 from s + h/2 k1, k3 at τ + h from
    s + h (2 k2 − k1), s + h/6 (k1 + 4 k2 + k3)."""
    ns = s.shape[0]
    sat = False
    if rk3_on(law):
        for st in range(2):
            if st == 0:
                for i in range(ns):
                    tmp[i] = s[i] + 0.5 * h * k1[i]
            else:
                for i in range(ns):
                    tmp[i] = s[i] + h * (2.0 * stages[0, i] - k1[i])
            sat |= _rhs_call(tmp, rm if st == 0 else r1, law, e, u, w2, wk, stages[st])
        for i in range(ns):
            out[i] = s[i] + h / 6.0 * (k1[i] + 4.0 * stages[0, i] + stages[1, i])
        return sat
    for st in range(3):
        if st == 0:
            for i in range(ns):
                tmp[i] = s[i] + 0.5 * h * k1[i]
        elif st == 1:
            for i in range(ns):
                tmp[i] = s[i] + 0.5 * h * stages[0, i]
        else:
            for i in range(ns):
                tmp[i] = s[i] + h * stages[1, i]
        sat |= _rhs_call(tmp, rm if st < 2 else r1, law, e, u, w2, wk, stages[st])
    for i in range(ns):
        out[i] = s[i] + h / 6.0 * (k1[i] + 2.0 * stages[0, i] + 2.0 * stages[1, i] + stages[2, i])
    return sat


@nb.njit(**JIT)
def nonlinear_range(j0, j1, refs, law, s0, dt, per_step, n_sub, n_samples, err_bound, out):
    """Fixed-step RK4 of the closed loop (controller, rotor clipping, Newton–Euler), drones j0..j1.

    A macro step of ``per_step`` samples (``per_step·dt`` s) is taken in ``n_sub`` RK4 steps; when per_step > 1 the
    samples inside it come from cubic Hermite interpolation of the state (same order as RK4).
    A drone stops at its first diverged step: non-finite state, tilt past 90°, |θ| near the
    Euler singularity (1.45 rad), or position error over ``err_bound`` m.
    """
    refs, law = uncounted(refs), uncounted(law)
    n = s0.shape[0]
    K = refs.freqs.shape[0]
    lag = refs.lag
    H = dt * per_step
    h = H / n_sub
    ns = s0.shape[1]  # 12, or 16 with integral action
    S = s0.copy()
    F = np.empty((n, ns))
    s = np.empty(ns)
    sa = np.empty(ns)
    fa = np.empty(ns)
    k1 = np.empty(ns)
    snew = np.empty(ns)
    k2 = np.empty(ns)
    stages = np.empty((3, ns))
    tmp = np.empty(ns)
    si = np.empty(ns)
    wk = np.empty(16)
    e = np.empty(12)
    u = np.empty(4)
    w2 = np.empty(4)
    res = np.empty(12)
    cs = np.empty((1, K, 2))
    rm = np.empty((9, 5))  # rows 4-7: a planned flight's scratch, row 8: the wind (``_kernels``)
    r1 = np.empty((9, 5))
    rq = np.empty((9, 5))
    alive = np.empty(n, dtype=np.bool_)  # (np.ones costs a first flight 0.2 s of compiling)
    for j in range(n):
        alive[j] = True
    # the working arrays are read and written through uncounted views (``_kernels.uncounted``):
    # passed to the calls below, each was counted on every call (a third of an estimator's
    # flight, perf); ``held`` keeps the arrays themselves alive to the end
    held = (F, s, sa, fa, k1, snew, k2, stages, tmp, si, wk, e, u, w2, res, cs, rm, r1, rq)
    F, s, sa, fa, k1, snew, k2, stages, tmp, si, wk, e, u, w2, res, cs, rm, r1, rq = uncounted_each(held)
    _reset(out.acc, j0, j1)
    for j in range(j0, j1):
        _ref(refs, j, -lag[j], cs, r1)
        for i in range(ns):
            s[i] = S[j, i]
        _rhs_call(s, r1, law, e, u, w2, wk, k2)
        for i in range(ns):
            F[j, i] = k2[i]
        _record(0, j, s, r1, law, e, u, w2, wk, out)
    n_macro = (n_samples - 1 + per_step - 1) // per_step
    for step in range(n_macro):
        t0 = step * H
        for j in range(j0, j1):
            if not alive[j]:
                continue
            lj = lag[j]
            for i in range(ns):
                s[i] = S[j, i]
            # a measurement at the step's end (an estimator's): recorded with the estimate before it, then x̂ corrected
            m = measurement_due(law, step, per_step, n_macro)
            if per_step > 1:  # the Hermite interpolation's start
                for i in range(ns):
                    sa[i] = s[i]
                    fa[i] = F[j, i]
            diverged = False
            for q in range(n_sub):
                ts = t0 + q * h - lj
                # one RK4 step; where a rotor hits its limit inside it, the right-hand side has a
                # kink there, so the step is redone in REFINE pieces to keep the accuracy of the
                # smooth parts (one call site of _rk4, so that its code is compiled once)
                pieces = 1
                r = 0
                while r < pieces:
                    if pieces == 1:
                        for i in range(ns):
                            k1[i] = F[j, i]
                        tr, hr = ts, h
                    else:
                        hr = h / REFINE
                        tr = ts + r * hr
                        _rhs_call(s, _ref(refs, j, tr, cs, rq), law, e, u, w2, wk, k1)
                    _ref(refs, j, tr + 0.5 * hr, cs, rm)
                    _ref(refs, j, tr + hr, cs, r1)
                    sat = _rk4(hr, s, k1, law, rm, r1, e, u, w2, wk, stages, tmp, snew)
                    if pieces == 1 and sat:
                        pieces = REFINE  # s is untouched: start again from it
                        continue
                    for i in range(ns):
                        s[i] = snew[i]
                    r += 1
                finite = True
                for i in range(ns):
                    if not math.isfinite(s[i]):
                        finite = False
                dx = r1[0, 0] - s[0]
                dy = r1[1, 0] - s[2]
                dz = r1[2, 0] - s[4]
                # tilt past 90° (cos φ cos θ ≤ 0) needs |φ| > 1.5 once |θ| ≤ 1.45 (both cosines are then
                # above 0.07): the two cosines only then, the same test without two libm calls a step
                if (
                    not finite
                    or abs(s[8]) > 1.45
                    or (abs(s[6]) > 1.5 and math.cos(s[6]) * math.cos(s[8]) <= 0.0)
                    or dx * dx + dy * dy + dz * dz > err_bound * err_bound
                ):
                    diverged = True
                    break
                # f at the new state is the next step's first stage (and the Hermite slope); a single-sample
                # step that ends on a measurement gets it from the corrected state below instead
                if q < n_sub - 1 or per_step > 1 or m < 0:
                    _rhs_call(s, r1, law, e, u, w2, wk, k2)
                    for i in range(ns):
                        F[j, i] = k2[i]
            if diverged:
                alive[j] = False
                out.acc[j, ACC_STOPPED] = step * per_step + 1
                continue
            for qq in range(1, per_step + 1):
                k = step * per_step + qq
                if k >= n_samples:
                    break
                if qq == per_step:  # the step's end: its state and reference as they are
                    for i in range(ns):
                        si[i] = s[i]
                    for c in range(4):
                        for d in range(5):
                            rq[c, d] = r1[c, d]
                else:
                    th = qq / per_step
                    h00 = (1.0 + 2.0 * th) * (1.0 - th) * (1.0 - th)
                    h10 = th * (1.0 - th) * (1.0 - th)
                    h01 = th * th * (3.0 - 2.0 * th)
                    h11 = th * th * (th - 1.0)
                    for i in range(ns):
                        si[i] = h00 * sa[i] + H * h10 * fa[i] + h01 * s[i] + H * h11 * F[j, i]
                    _ref(refs, j, k * dt - lj, cs, rq)
                _record(k, j, si, rq, law, e, u, w2, wk, out)  # one call site for both kinds of sample
            measured_if_on(m, s, refs, law, j, r1, e, u, w2, wk, res, k2, F)
            for i in range(ns):
                S[j, i] = s[i]
    keep_alive(held)


def plan_sums(refs, t, j0, width, cs, ref, P1, X0, X1, X2, X3, X4):  # pragma: no cover - compiled via its overload
    """A planned flight's reference sums at time t (``linear_block``'s X0..X4, P1 zero) from
    :func:`~quadcore._kernels.planned_reference`; nothing for a flight without a plan."""
    raise NotImplementedError


@overload(plan_sums, inline="always")
def _plan_sums(refs, t, j0, width, cs, ref, P1, X0, X1, X2, X3, X4):
    if not _on(refs.types[refs.fields.index("sched")]):
        return lambda refs, t, j0, width, cs, ref, P1, X0, X1, X2, X3, X4: None

    def planned(refs, t, j0, width, cs, ref, P1, X0, X1, X2, X3, X4):
        for q in range(width):
            planned_reference(refs.poly, refs.cos_amp, refs.sin_amp, refs.freqs, refs.plag, refs.sched, j0 + q, t, cs, ref)
            for c in range(4):
                P1[c, q] = 0.0
                X0[c, q] = ref[c, 0]
                X1[c, q] = ref[c, 1]
                X2[c, q] = ref[c, 2]
            for c in range(2):
                X3[c, q] = ref[c, 3]
                X4[c, q] = ref[c, 4]

    return planned


EST_STATE = (0, 1, -1, -1, 2, 3, -1, -1, 4, 5, 10, 11)  # error row → the state it is the error of (unit scale; −1: an angle, scaled by g)
BLOCK = 64  # drones flown together: their working arrays stay in the L1/L2 cache


@nb.njit(**JIT)
def linear_block(j0, j1, refs, law, e0, phi, gam, blocks, dt, n_samples, out):
    """Exact sampled solution of the linear closed loop: e_{k+1} = Φ e_k, Φ = exp(A_cl dt).

    With perfect feedforward the thesis's linear model has error dynamics ė = A_cl e exactly, so
    the state follows from the reference and the error (eqs. 31–34 inverted). ``phi`` is 12×12
    (16×16 with integral action) block-diagonal by chain; ``blocks`` (4, 5) lists each chain's
    error indices (−1 padded), (0:4, 4:8, 8:10, 10:12) without integral action. Each harmonic of each reference channel
    is held as the pair (v0, v1) = (a cos θ + b sin θ, b cos θ − a sin θ), θ = ω(t − lag), which
    advances by one rotation per sample instead of new sines and cosines; only the derivatives
    the outputs need are summed. Drones j0..j1 are held as structure of arrays (quantity, drone),
    so the inner loops run over drones without branches; the outputs, interleaved per drone,
    are scattered in a separate loop. The input (for the rotor speeds) is the shared control
    law ``law_inputs``. With drag (``gam`` (ne, 3), else (1, 3)) the step is
    e_{k+1} = Φ e_k + Γ d_k, d_k = (D/m)(v_r − w) held over the step (``ControllerDesign.air_step``).
    """
    poly, cos_amp, sin_amp, freqs, lag = refs.poly, refs.cos_amp, refs.sin_amp, refs.freqs, refs.lag
    gains, phys, mix_inv, integral = law.gains, law.cphys, law.mix_inv, law.integral
    out_pos, out_ref, out_att, out_state, out_rotor, acc = out.pos, out.ref, out.att, out.state, out.rotor, out.acc
    width = j1 - j0
    K = freqs.shape[0]
    g, mass, wmax2 = phys[0], phys[1], law.phys[6] * law.phys[6]
    ne = e0.shape[1]  # 12, or 16 with the integrals of the errors
    full_state = out_state.shape[0] > 1
    rotors = out_rotor.shape[0] > 1
    air = gam.shape[0] > 1
    calm = refs.wind.shape[0] < 2
    drag = law.drag
    Dst = np.zeros((6, width))  # this sample's disturbances: d = (D/m)(v_r − w) per translational chain, then w
    # with an estimator the rows ne0 … ne0 + 11 of E are the estimation error η = e − ê
    estimating = law.est_gain.shape[0] > 1
    ne0 = ne - 12 if estimating else ne
    every = law.est_every
    Eh = np.empty((16, width))  # the errors the controller sees (ê) when estimating
    E = np.empty((ne, width))
    En = np.empty((ne, width))
    V0 = np.empty((4, K, width))
    V1 = np.empty((4, K, width))
    P0 = np.empty((4, width))
    P1 = np.empty((4, width))
    # the reference's sums at this sample: X0 value; X1, X2, X3, X4 the harmonic parts of its derivatives
    X0 = np.empty((4, width))
    X1 = np.empty((4, width))
    X2 = np.empty((4, width))
    X3 = np.empty((2, width))
    X4 = np.empty((2, width))
    Y = np.empty((13, width))  # this sample's outputs: position, reference, attitude, ω² of the 4 rotors
    lg = np.empty(width)
    sat = np.zeros(width, dtype=np.int64)
    top = np.zeros(width)
    rot = np.empty((K, 2))
    pcs = np.empty((1, K, 2))  # a planned flight's working arrays (plan_sums)
    pref = np.empty((8, 5))
    for kk in range(K):
        rot[kk, 0] = math.cos(freqs[kk] * dt)
        rot[kk, 1] = math.sin(freqs[kk] * dt)
    for q in range(width):
        j = j0 + q
        lg[q] = lag[j]
        for i in range(ne):
            E[i, q] = e0[j, i]
        for c in range(4):
            P0[c, q] = poly[j, c, 0]
            P1[c, q] = poly[j, c, 1]
            for kk in range(K):
                cth = math.cos(-freqs[kk] * lag[j])
                sth = math.sin(-freqs[kk] * lag[j])
                a, b = cos_amp[j, c, kk], sin_amp[j, c, kk]
                V0[c, kk, q] = a * cth + b * sth
                V1[c, kk, q] = b * cth - a * sth
    _reset(acc, j0, j1)
    m00, m01, m02, m03 = mix_inv[0, 0], mix_inv[0, 1], mix_inv[0, 2], mix_inv[0, 3]
    m10, m11, m12, m13 = mix_inv[1, 0], mix_inv[1, 1], mix_inv[1, 2], mix_inv[1, 3]
    m20, m21, m22, m23 = mix_inv[2, 0], mix_inv[2, 1], mix_inv[2, 2], mix_inv[2, 3]
    m30, m31, m32, m33 = mix_inv[3, 0], mix_inv[3, 1], mix_inv[3, 2], mix_inv[3, 3]
    for k in range(n_samples):
        t = k * dt
        # the reference: value and the derivatives used below (d²/dt² of all, d⁴/dt⁴ of x and y)
        for c in range(4):
            for q in range(width):
                X0[c, q] = P0[c, q] + P1[c, q] * (t - lg[q])
                X2[c, q] = 0.0
            for kk in range(K):
                w2_ = freqs[kk] * freqs[kk]
                for q in range(width):
                    X0[c, q] += V0[c, kk, q]
                    X2[c, q] -= w2_ * V0[c, kk, q]
        for c in range(2):
            for q in range(width):
                X4[c, q] = 0.0
            for kk in range(K):
                w2_ = freqs[kk] * freqs[kk]
                for q in range(width):
                    X4[c, q] += w2_ * w2_ * V0[c, kk, q]
        if full_state or air:  # first and third derivatives: only the full state and the drag need them
            for c in range(4):
                for q in range(width):
                    X1[c, q] = 0.0
                for kk in range(K):
                    w = freqs[kk]
                    for q in range(width):
                        X1[c, q] += w * V1[c, kk, q]
            for c in range(2):
                for q in range(width):
                    X3[c, q] = 0.0
                for kk in range(K):
                    w = freqs[kk]
                    for q in range(width):
                        X3[c, q] -= w * w * w * V1[c, kk, q]
        plan_sums(refs, t, j0, width, pcs, pref, P1, X0, X1, X2, X3, X4)
        # outputs and the input law (eq. 36 corrected) with the rotor speeds it asks for, in
        # short loops over few arrays each (LLVM vectorises the rotor-limit loop only so, as the
        # kernel's assembly shows)
        for q in range(width):
            Y[0, q] = X0[0, q] - E[0, q]
            Y[1, q] = X0[1, q] - E[4, q]
            Y[2, q] = X0[2, q] - E[8, q]
            Y[3, q] = X0[0, q]
            Y[4, q] = X0[1, q]
            Y[5, q] = X0[2, q]
            Y[6, q] = (E[6, q] - X2[1, q]) / g
            Y[7, q] = (X2[0, q] - E[2, q]) / g
            Y[8, q] = X0[3, q] - E[10, q]
        C = E
        if estimating:
            for i in range(ne0):
                for q in range(width):
                    Eh[i, q] = E[i, q] - E[ne0 + i, q] if i < 12 else E[i, q]
            C = Eh
        for q in range(width):
            zi = integral_rows(C, q, integral)
            u0, u1, u2, u3 = law_inputs(
                (C[0, q], C[1, q], C[2, q], C[3, q]), (C[4, q], C[5, q], C[6, q], C[7, q]), (C[8, q], C[9, q]),
                (C[10, q], C[11, q]), zi, integral, X4[0, q], X4[1, q], X2[2, q], X2[3, q], gains, phys,
            )  # fmt: skip
            thrust = mass * g + u0
            Y[9, q] = m00 * thrust + m01 * u1 + m02 * u2 + m03 * u3
            Y[10, q] = m10 * thrust + m11 * u1 + m12 * u2 + m13 * u3
            Y[11, q] = m20 * thrust + m21 * u1 + m22 * u2 + m23 * u3
            Y[12, q] = m30 * thrust + m31 * u1 + m32 * u2 + m33 * u3
        for q in range(width):
            lo = min(min(Y[9, q], Y[10, q]), min(Y[11, q], Y[12, q]))
            hi = max(max(Y[9, q], Y[10, q]), max(Y[11, q], Y[12, q]))
            sat[q] += (lo < 0.0) | (hi > wmax2)
            top[q] = max(top[q], hi)
        for q in range(width):
            j = j0 + q
            for i in range(3):
                out_pos[k, j, i] = Y[i, q]
                out_ref[k, j, i] = Y[3 + i, q]
                out_att[k, j, i] = Y[6 + i, q]
        if rotors:
            for q in range(width):
                for i in range(4):  # the speeds the rotors can actually turn
                    out_rotor[k, j0 + q, i] = math.sqrt(min(max(Y[9 + i, q], 0.0), wmax2))
        if full_state:
            for q in range(width):
                j = j0 + q
                out_state[k, j, 0] = Y[0, q]
                out_state[k, j, 1] = P1[0, q] + X1[0, q] - E[1, q]
                out_state[k, j, 2] = Y[1, q]
                out_state[k, j, 3] = P1[1, q] + X1[1, q] - E[5, q]
                out_state[k, j, 4] = Y[2, q]
                out_state[k, j, 5] = P1[2, q] + X1[2, q] - E[9, q]
                out_state[k, j, 6] = Y[6, q]
                out_state[k, j, 7] = (E[7, q] - X3[1, q]) / g
                out_state[k, j, 8] = Y[7, q]
                out_state[k, j, 9] = (X3[0, q] - E[3, q]) / g
                out_state[k, j, 10] = Y[8, q]
                out_state[k, j, 11] = P1[3, q] + X1[3, q] - E[11, q]
            if estimating and out.est.shape[0] > 1:  # x̂ = x + ε, ε from η = M ε (``sensing.error_map``)
                for q in range(width):
                    j = j0 + q
                    for i in (0, 1, 4, 5, 8, 9, 10, 11):
                        out.est[k, j, EST_STATE[i]] = out_state[k, j, EST_STATE[i]] + E[ne0 + i, q]
                    out.est[k, j, 8] = out_state[k, j, 8] + E[ne0 + 2, q] / g
                    out.est[k, j, 9] = out_state[k, j, 9] + E[ne0 + 3, q] / g
                    out.est[k, j, 6] = out_state[k, j, 6] - E[ne0 + 6, q] / g
                    out.est[k, j, 7] = out_state[k, j, 7] - E[ne0 + 7, q] / g
        # tilt = acos(cos φ cos θ) ≤ sqrt(φ² + θ²): exact only where it can be a new maximum
        for q in range(width):
            j = j0 + q
            if Y[6, q] * Y[6, q] + Y[7, q] * Y[7, q] > acc[j, ACC_TILT] * acc[j, ACC_TILT]:
                tilt = math.acos(min(1.0, max(-1.0, math.cos(Y[6, q]) * math.cos(Y[7, q]))))
                if tilt > acc[j, ACC_TILT]:
                    acc[j, ACC_TILT] = tilt
                    acc[j, ACC_TILT_SAMPLE] = k
        if air:
            for c in range(3):
                for q in range(width):
                    wc = 0.0 if calm else refs.wind[k, j0 + q, c]
                    Dst[c, q] = drag[c] * (P1[c, q] + X1[c, q] - wc)
                    Dst[3 + c, q] = wc
        if estimating and k > 0 and k % every == 0:  # a measurement (recorded with the estimate before it): η⁺ = J η⁻ + (M K) v
            _measure_errors(E, ne0, law.est_jump, law.est_mgain, refs.noise, k // every - 1, j0, width, En)
        # advance the errors exactly, block by block, and the harmonics by one rotation
        for b in range(4):
            for ri in range(blocks.shape[1]):
                r = blocks[b, ri]
                if r < 0:
                    break
                for q in range(width):
                    En[r, q] = 0.0
                for ci in range(blocks.shape[1]):
                    c = blocks[b, ci]
                    if c < 0:
                        break
                    p = phi[r, c]
                    for q in range(width):
                        En[r, q] += p * E[c, q]
                if air and b < 3:
                    for col in range(b, gam.shape[1], 3):  # d, and with an estimator the wind on η
                        gr = gam[r, col]
                        for q in range(width):
                            En[r, q] += gr * Dst[col, q]
        E, En = En, E
        for c in range(4):
            for kk in range(K):
                cr, sr = rot[kk, 0], rot[kk, 1]
                for q in range(width):
                    a0 = V0[c, kk, q]
                    V0[c, kk, q] = a0 * cr + V1[c, kk, q] * sr
                    V1[c, kk, q] = V1[c, kk, q] * cr - a0 * sr
    for q in range(width):
        acc[j0 + q, ACC_TOP_W2] = top[q]
        acc[j0 + q, ACC_SATURATED] = sat[q]


@nb.njit(**JIT)
def _measure_errors(E, ne0, J, MK, noise, m, j0, width, tmp):
    """η⁺ = J η⁻ + (M K) v for the estimation-error rows ne0 … ne0 + 11 of E, measurement m (``tmp`` scratch rows)."""
    ny = MK.shape[1]
    for r in range(12):
        for q in range(width):
            acc = 0.0
            for c in range(12):
                acc += J[r, c] * E[ne0 + c, q]
            for i in range(ny):
                acc += MK[r, i] * noise[m, j0 + q, i]
            tmp[r, q] = acc
    for r in range(12):
        for q in range(width):
            E[ne0 + r, q] = tmp[r, q]


@nb.njit(**JIT)
def error_norms(ref, pos, out):
    """out[k, j] = ‖ref[k, j] − pos[k, j]‖ in one pass (numpy's norm makes three temporaries)."""
    for k in range(ref.shape[0]):
        for j in range(ref.shape[1]):
            dx = ref[k, j, 0] - pos[k, j, 0]
            dy = ref[k, j, 1] - pos[k, j, 1]
            dz = ref[k, j, 2] - pos[k, j, 2]
            out[k, j] = math.sqrt(dx * dx + dy * dy + dz * dz)


@nb.njit(**JIT)
def min_separation(pos, n_valid, safety, close):
    """Closest pair over samples 0..n_valid−1: returns (distance m, sample, i, j).

    At each sample the drones are kept sorted by x (insertion sort from the previous order,
    nearly linear) and swept: forward within the best distance so far for the minimum, and,
    for drones not yet flagged, both ways within ``safety``. ``close`` (n,) gets the first
    sample at which each drone came within ``safety`` m of another (−1 if never). A flagged
    drone costs only the minimum's sweep, so dense formations stay near O(n) per sample.
    """
    n = pos.shape[1]
    best = np.inf
    bk, bi, bj = -1, -1, -1
    for i in range(n):
        close[i] = -1
    if n < 2 or n_valid < 1:
        return best, bk, bi, bj
    s2 = safety * safety
    order = np.empty(n, dtype=np.int64)  # sorted by x at sample 0 by the insertion sort below (np.argsort costs 1.5 s
    for i in range(n):  # to compile, np.arange 0.2 s)
        order[i] = i
    for k in range(n_valid):
        for a in range(1, n):  # insertion sort by x at sample k
            v = order[a]
            x = pos[k, v, 0]
            b = a - 1
            while b >= 0 and pos[k, order[b], 0] > x:
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = v
        for a in range(n):
            ia = order[a]
            xa, ya, za = pos[k, ia, 0], pos[k, ia, 1], pos[k, ia, 2]
            for b in range(a + 1, n):
                ib = order[b]
                dx = pos[k, ib, 0] - xa
                if dx >= best:
                    break
                dy = pos[k, ib, 1] - ya
                dz = pos[k, ib, 2] - za
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
                if d < best:
                    best = d
                    bk = k
                    bi = min(ia, ib)
                    bj = max(ia, ib)
            if close[ia] >= 0:
                continue
            for step in (1, -1):
                b = a + step
                while 0 <= b < n and close[ia] < 0:
                    ib = order[b]
                    dx = pos[k, ib, 0] - xa
                    if dx * step > safety:
                        break
                    dy = pos[k, ib, 1] - ya
                    dz = pos[k, ib, 2] - za
                    if dx * dx + dy * dy + dz * dz < s2:
                        close[ia] = k
                    b += step
    return best, bk, bi, bj
