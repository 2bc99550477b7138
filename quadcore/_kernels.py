"""Compiled pieces of the model and controller (numba), shared by the loops in ``_loops``.

Private: the public API is in ``model.py`` and ``simulate.py``.

Packed layouts shared by the kernels
-----------------------------------
- reference terms (see ``tracks.TrackTerms``): ``poly`` (n, 4 channels, 2 powers),
  ``cos_amp``, ``sin_amp`` (n, 4, K) and ``freqs`` (K,), evaluated at τ = t − ``lag[j]``.
  Channels are (x, y, z, ψ); ``ref`` is (4 channels, 5 derivative orders); the loops give it
  8 rows, the last 4 a scratch for the blends of a planned flight.
- a planned flight (``plan.Plan``: formation changes, take-off, landing) stacks P phases of
  terms, phase p of drone j in row p·n + j with its lag ``plag[p·n + j]``; ``sched`` (P − 1, 2)
  holds each blend's start and duration (s, absolute time), and the loops' ``lag`` is zero. A
  flight without a plan has ``sched`` = ``OFF`` (1-d): its loops never compile the blends.
- ``phys``: [g, m, Ixx, Iyy, Izz, I_M, omega_max] (SI units) of the drone flown; ``cphys`` the
  same for the drone the controller was designed for (``controller.design_params``).
- ``gains``: 16 numbers, [kx1..kx4, ky1..ky4, kz1, kz2, kψ1, kψ2] with ε = −K e (eq. 43), then
  the integrators' [kx0, ky0, kz0, kψ0] (used only with integral action).
- ``mix`` (4, 4): ω² → [T, τφ, τθ, τψ] of the drone flown; ``mix_inv`` the controller's inverse.
- a state is 12 numbers (``model.STATE_NAMES``), or 16 with integral action: the integrals of
  the position errors e₁, e₅, e₉ and of the yaw error e₁₁ appended.

The loops take these grouped: :class:`Refs` (the references), :class:`Law` (controller and
model constants) and :class:`Outputs` (the arrays they fill).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba as nb
import numpy as np
from numba.core import cgutils, types
from numba.extending import intrinsic, overload

CALM = np.zeros((1, 1, 3))  # no wind samples: still air


class Refs(NamedTuple):
    """The drones' references: terms (``tracks.TrackTerms``) and time lags (n,), s; for a
    planned flight the phases' lags ``plag`` and the blends' schedule ``sched`` (else ``OFF``);
    the wind each drone meets, ``wind`` (n_t, n, 3) m/s on the sample grid (``wrate`` Hz,
    interpolated linearly between samples), or ``CALM`` (1, 1, 3) in still air."""

    poly: np.ndarray
    cos_amp: np.ndarray
    sin_amp: np.ndarray
    freqs: np.ndarray
    lag: np.ndarray
    plag: np.ndarray
    sched: np.ndarray
    wind: np.ndarray = CALM
    wrate: float = 1.0
    noise: np.ndarray = np.zeros((1, 1, 1))  # (n_measurements, n, ny): each measurement's noise (an estimator's)


class Law(NamedTuple):
    """What the control law and the model need: gains (16,), phys and cphys (7,), mix and
    mix_inv (4, 4), and the law's options, integral action and flat (exact) feedforward, each
    ``ON`` or ``OFF``: arrays whose *type* (ndim) differs, so that numba compiles a loop per
    option set and the default one carries no trace of the others (a run-time flag made the
    nonlinear loop 3-4x slower)."""

    gains: np.ndarray
    phys: np.ndarray
    mix: np.ndarray
    mix_inv: np.ndarray
    cphys: np.ndarray
    integral: np.ndarray
    flat: np.ndarray
    drag: np.ndarray = np.zeros(3)  # D / m per axis (1/s) of the drone flown: ẍ gets −(D/m)(v − w)
    # a state estimator (``sensing``), or (1, 1) arrays without one: the correction gain K (12, ny) of
    # x̂⁺ = x̂⁻ + K (y − C x̂⁻), the measured states (ny,), samples per measurement, the linear loop's
    # jump of the estimation error in error coordinates (12, 12) and noise gain (12, ny), and the
    # drag rates of the drone the controller was designed for (its estimator's model)
    # ON: the nonlinear loop compiles the estimator's prediction (see ``estimator_if_on``); ON holding 3
    # asks it for third-order steps (``simulate.RK3_STEP_TIMES_POLE``)
    est: np.ndarray = np.zeros(1)
    est_gain: np.ndarray = np.zeros((1, 1))
    est_idx: np.ndarray = np.zeros(1, dtype=np.int64)
    est_every: int = 1
    est_jump: np.ndarray = np.zeros((1, 1))
    est_mgain: np.ndarray = np.zeros((1, 1))
    cdrag: np.ndarray = np.zeros(3)


ON = np.zeros((1, 1))  # an option that is on: 2-d (the kernels test .ndim, known when compiling)
OFF = np.zeros(1)


class Outputs(NamedTuple):
    """What a flight loop fills: pos, ref, att (n_t, n, 3); state (n_t, n, 12) and rotor
    (n_t, n, 4), or (1, 1, ·) when not recorded; acc (n, N_ACC), columns ACC_*; est (n_t, n, 12)
    the estimator's x̂ when recorded."""

    pos: np.ndarray
    ref: np.ndarray
    att: np.ndarray
    state: np.ndarray
    rotor: np.ndarray
    acc: np.ndarray
    est: np.ndarray = np.empty((1, 1, 12))


# per-drone accumulator columns of Outputs.acc
ACC_TILT = 0  # largest tilt, rad
ACC_TILT_SAMPLE = 1  # the sample it happened at
ACC_TOP_W2 = 2  # largest commanded ω², rad²/s²
ACC_SATURATED = 3  # samples with a command outside [0, ω_max]
ACC_STOPPED = 4  # first sample not reached (−1: flew to the end)
N_ACC = 5

JIT: dict[str, Any] = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")
# The small helpers are inlined into their callers at numba's IR level: without it the nonlinear
# loop ran 4x slower (21 drones 39 ms instead of 9.4). Each inlined copy costs compile time on a
# user's first flight, so the loops keep few: the whole right-hand side is one compiled function
# (``_loops._rhs_call``) with its helpers inlined, called from every site.
INLINE: dict[str, Any] = dict(JIT, inline="always")


def _view(context, builder, arr, value):
    src = context.make_array(arr)(context, builder, value=value)
    view = context.make_array(arr)(context, builder)
    view.meminfo = cgutils.get_null_value(src.meminfo.type)
    view.parent = cgutils.get_null_value(src.parent.type)
    for name in ("nitems", "itemsize", "data", "shape", "strides"):
        setattr(view, name, getattr(src, name))
    return view._getvalue()


@intrinsic
def _uncounted(typingctx, arr):
    """A view of array ``arr`` with no reference count (a NULL meminfo), valid while ``arr`` lives."""
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, sig, args):
        return _view(context, builder, arr, args[0])

    return arr(arr), codegen


@intrinsic
def _uncounted_each(typingctx, arrs):
    """The tuple of :func:`_uncounted` views of the arrays in tuple ``arrs``: a function's working
    arrays, each held by ``arrs`` until its ``keep_alive`` (a view of an array whose last use
    this was would point to freed memory: numba frees an array after its last use)."""
    items: Any = getattr(arrs, "types", ()) if isinstance(arrs, types.BaseTuple) else ()
    if not items or not all(isinstance(a, types.Array) for a in items):
        return None

    def codegen(context, builder, sig, args):
        out = cgutils.get_null_value(context.get_value_type(sig.return_type))
        for i, a in enumerate(items):
            out = builder.insert_value(out, _view(context, builder, a, builder.extract_value(args[0], i)), i)
        return out

    return arrs(arrs), codegen


@intrinsic
def _keep_alive(typingctx, held):
    """A use of ``held`` that generates no code: numba keeps it (and the arrays it holds) alive up to here."""

    def codegen(context, builder, sig, args):
        return context.get_dummy_value()

    return types.none(held), codegen


uncounted_each: Any = _uncounted_each  # called from compiled code (numba supplies the typing context)
keep_alive: Any = _keep_alive


def uncounted(group):  # pragma: no cover - compiled only through its overload below
    """``group`` (a Refs or Law: what the loops only read) with every array an :func:`_uncounted` view."""
    raise NotImplementedError


# numba counts references to every array a function gets or an inlined helper's parameter
# copies, with an atomic add and subtract each: passing ``refs`` and ``law`` (23 arrays) down the
# loops' helpers spent 20 % (still air) to 38 % (an estimator's flight) of the nonlinear loop in
# NRT_incref/NRT_decref (perf). The loops' argument groups live for the whole call (the caller
# holds them), so the loops read uncounted views of them: the counts become no-ops. The loops'
# own working arrays are used through such views too (``uncounted_each``, held to the end by
# ``keep_alive``: bit for bit the same flights). Not the caller's outputs: stores through views of
# them were lost (seen, not understood; again with the arrays held by ``keep_alive``), and inlined
# (inline="always") the group's views lost their stores too, so this is a call.
@overload(uncounted, jit_options=JIT)  # type: ignore[arg-type]  # (numba types its options as a TypedDict)
def _uncounted_group(group):
    u: Any = _uncounted  # called from compiled code (numba supplies the typing context)
    if group.instance_class is Refs:
        return lambda group: Refs(u(group.poly), u(group.cos_amp), u(group.sin_amp), u(group.freqs), u(group.lag), u(group.plag),
                                  u(group.sched), u(group.wind), group.wrate, u(group.noise))  # fmt: skip
    if group.instance_class is Law:
        return lambda group: Law(u(group.gains), u(group.phys), u(group.mix), u(group.mix_inv), u(group.cphys), u(group.integral),
                                 u(group.flat), u(group.drag), u(group.est), u(group.est_gain), u(group.est_idx), group.est_every,
                                 u(group.est_jump), u(group.est_mgain), u(group.cdrag))  # fmt: skip
    return None


@nb.njit(**INLINE)
def reference_at(poly, cos_amp, sin_amp, j, freqs, tau, ref_cs, ref):
    """Fill ``ref`` (4, 5) with drone j's channel derivatives of order 0..4 at time ``tau``.

    Terms: a₀ + a₁τ + Σ_k (α_k cos ω_kτ + β_k sin ω_kτ) (``tracks.TrackTerms``, 2 powers).
    """
    for kk in range(freqs.shape[0]):
        x = freqs[kk] * tau  # one argument for both (LLVM then makes them one sincos call)
        c, s = math.cos(x), math.sin(x)
        ref_cs[0, kk, 0] = c
        ref_cs[0, kk, 1] = s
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
def _horner(row, u):
    v = 0.0
    for k in range(9, -1, -1):
        v = v * u + row[k]
    return v


@nb.njit(**INLINE)
def smooth_step(u, T):
    """s and its first four time derivatives at u = (t − t₀)/T ∈ [0, 1] of a blend lasting T s."""
    return (_horner(STEP_TABLE[0], u), _horner(STEP_TABLE[1], u) / T, _horner(STEP_TABLE[2], u) / (T * T),
            _horner(STEP_TABLE[3], u) / (T * T * T), _horner(STEP_TABLE[4], u) / (T * T * T * T))  # fmt: skip


@nb.njit(**JIT)
def planned_reference(poly, cos_amp, sin_amp, freqs, plag, sched, j, t, cs, ref):
    """Drone j's planned reference at absolute time ``t`` into ``ref`` (8, 5; rows 4-7 scratch):
    its phase's terms, or inside a blend (1 − s) r_a + s r_b with every derivative by Leibniz's
    rule, r⁽ᵈ⁾ = r_a⁽ᵈ⁾ + Σₖ C(d, k) s⁽ᵏ⁾ (r_b − r_a)⁽ᵈ⁻ᵏ⁾."""
    n = plag.shape[0] // (sched.shape[0] + 1)
    p = 0
    while p < sched.shape[0] and t >= sched[p, 0]:
        p += 1
    row = p * n + j
    if p == 0 or t >= sched[p - 1, 0] + sched[p - 1, 1]:
        reference_at(poly, cos_amp, sin_amp, row, freqs, t - plag[row], cs, ref)
        return
    a = row - n
    reference_at(poly, cos_amp, sin_amp, a, freqs, t - plag[a], cs, ref)
    for c in range(4):
        for d in range(5):
            ref[4 + c, d] = ref[c, d]
    reference_at(poly, cos_amp, sin_amp, row, freqs, t - plag[row], cs, ref)
    w0, w1, w2, w3, w4 = smooth_step((t - sched[p - 1, 0]) / sched[p - 1, 1], sched[p - 1, 1])
    for c in range(4):
        q0 = ref[c, 0] - ref[4 + c, 0]
        q1 = ref[c, 1] - ref[4 + c, 1]
        q2 = ref[c, 2] - ref[4 + c, 2]
        q3 = ref[c, 3] - ref[4 + c, 3]
        q4 = ref[c, 4] - ref[4 + c, 4]
        ref[c, 0] = ref[4 + c, 0] + w0 * q0
        ref[c, 1] = ref[4 + c, 1] + w0 * q1 + w1 * q0
        ref[c, 2] = ref[4 + c, 2] + w0 * q2 + 2.0 * w1 * q1 + w2 * q0
        ref[c, 3] = ref[4 + c, 3] + w0 * q3 + 3.0 * w1 * q2 + 3.0 * w2 * q1 + w3 * q0
        ref[c, 4] = ref[4 + c, 4] + w0 * q4 + 4.0 * w1 * q3 + 6.0 * w2 * q2 + 4.0 * w3 * q1 + w4 * q0


@nb.njit(**JIT)
def planned_grid(poly, cos_amp, sin_amp, freqs, plag, sched, t, out):
    """Planned references of all drones on a time grid: ``out`` (n_t, n_drones, 4, 5)."""
    ref = np.empty((8, 5))
    cs = np.empty((1, freqs.shape[0], 2))
    for j in range(out.shape[1]):
        for k in range(t.shape[0]):
            planned_reference(poly, cos_amp, sin_amp, freqs, plag, sched, j, t[k], cs, ref)
            for c in range(4):
                for d in range(5):
                    out[k, j, c, d] = ref[c, d]


def reference_of(refs, j, tau, cs, ref):  # pragma: no cover - compiled only through its overload below
    """Drone j's reference at τ (the loops' time less ``refs.lag[j]``): its terms, or its plan."""
    raise NotImplementedError


# Compiled once and called, not inlined: its five inlined copies in the nonlinear loop cost a
# first flight 2-3 s of compiling (fig09 nonlinear cold 16.4-16.9 s inlined, 11.3-11.8 s called)
# for no measurable speed (fig14 nonlinear warm 11.8-12.3 ms either way).
@overload(reference_of, jit_options=JIT)  # type: ignore[arg-type]  # (numba types its options as a TypedDict)
def _reference_of(refs, j, tau, cs, ref):
    if not _on(refs.types[refs.fields.index("sched")]):

        def terms(refs, j, tau, cs, ref):
            reference_at(refs.poly, refs.cos_amp, refs.sin_amp, j, refs.freqs, tau, cs, ref)

        return terms

    def planned(refs, j, tau, cs, ref):
        planned_reference(refs.poly, refs.cos_amp, refs.sin_amp, refs.freqs, refs.plag, refs.sched, j, tau, cs, ref)

    return planned


@nb.njit(**INLINE)
def errors_from_state(s, ref, g, e, o=0):
    """Error states e₁..e₁₂ (thesis eqs. 31–34) of state ``s[o:o + 12]`` against ``ref``."""
    e[0] = ref[0, 0] - s[o + 0]
    e[1] = ref[0, 1] - s[o + 1]
    e[2] = ref[0, 2] - g * s[o + 8]
    e[3] = ref[0, 3] - g * s[o + 9]
    e[4] = ref[1, 0] - s[o + 2]
    e[5] = ref[1, 1] - s[o + 3]
    e[6] = ref[1, 2] + g * s[o + 6]
    e[7] = ref[1, 3] + g * s[o + 7]
    e[8] = ref[2, 0] - s[o + 4]
    e[9] = ref[2, 1] - s[o + 5]
    e[10] = ref[3, 0] - s[o + 10]
    e[11] = ref[3, 1] - s[o + 11]


def _on(option_type) -> bool:
    """Whether an option array's type says "on" (``ON`` is 2-d, ``OFF`` 1-d)."""
    return option_type.ndim > 1


# Integral action, chosen when compiling by the type of ``law.integral`` (see ``Law``): the
# default loops never compile its code (each inlined copy costs a user's first flight seconds).
def with_integral(eps1, eps2, eps3, eps4, zi, gains, integral):  # pragma: no cover - compiled via its overload
    """ε with the integrators' feedback −k₀∫e added when integral action is on."""
    raise NotImplementedError


@overload(with_integral, inline="always")
def _with_integral(eps1, eps2, eps3, eps4, zi, gains, integral):
    if not _on(integral):
        return lambda eps1, eps2, eps3, eps4, zi, gains, integral: (eps1, eps2, eps3, eps4)

    def on(eps1, eps2, eps3, eps4, zi, gains, integral):
        return eps1 - gains[12] * zi[0], eps2 - gains[13] * zi[1], eps3 - gains[14] * zi[2], eps4 - gains[15] * zi[3]

    return on


def integral_states(s, integral):  # pragma: no cover - compiled via its overload
    """The error integrals held in state ``s`` (zeros without integral action)."""
    raise NotImplementedError


@overload(integral_states, inline="always")
def _integral_states(s, integral):
    if not _on(integral):
        return lambda s, integral: (0.0, 0.0, 0.0, 0.0)
    return lambda s, integral: (s[12], s[13], s[14], s[15])


def integral_rows(E, q, integral):  # pragma: no cover - compiled via its overload
    """The error integrals of drone column ``q`` of the linear loop's errors ``E`` (16, width)."""
    raise NotImplementedError


@overload(integral_rows, inline="always")
def _integral_rows(E, q, integral):
    if not _on(integral):
        return lambda E, q, integral: (0.0, 0.0, 0.0, 0.0)
    return lambda E, q, integral: (E[12, q], E[13, q], E[14, q], E[15, q])


def integral_rates(ds, e, integral):  # pragma: no cover - compiled via its overload
    """d/dt of the error integrals into ``ds[12:16]`` (nothing without integral action)."""
    raise NotImplementedError


@overload(integral_rates, inline="always")
def _integral_rates(ds, e, integral):
    if not _on(integral):
        return lambda ds, e, integral: None

    def on(ds, e, integral):
        ds[12] = e[0]
        ds[13] = e[4]
        ds[14] = e[8]
        ds[15] = e[10]

    return on


@nb.njit(**INLINE)
def feedback(ex, ey, ez, ep, zi, integral, gains):
    """ε = −K e per chain (eq. 43): ``ex``, ``ey`` (4 errors each), ``ez``, ``ep`` (2 each) are
    the chains' error states, ``zi`` their integrals (fed back only when the option array
    ``integral`` is ``ON``)."""
    eps1 = -(gains[0] * ex[0] + gains[1] * ex[1] + gains[2] * ex[2] + gains[3] * ex[3])
    eps2 = -(gains[4] * ey[0] + gains[5] * ey[1] + gains[6] * ey[2] + gains[7] * ey[3])
    eps3 = -(gains[8] * ez[0] + gains[9] * ez[1])
    eps4 = -(gains[10] * ep[0] + gains[11] * ep[1])
    return with_integral(eps1, eps2, eps3, eps4, zi, gains, integral)


@nb.njit(**INLINE)
def law_inputs(ex, ey, ez, ep, zi, integral, ref_x4, ref_y4, ref_z2, ref_psi2, gains, phys):
    """The thesis's control law, the one place it is written (eq. 36 corrected, ε = −K e).

    Errors as in :func:`feedback`; ``ref_x4``, ``ref_y4`` the references' 4th derivatives,
    ``ref_z2``, ``ref_psi2`` the 2nd (the hover feedforward). Returns u = (T − m g, τφ, τθ, τψ).
    Both simulators call it.
    """
    g, m, Ixx, Iyy, Izz = phys[0], phys[1], phys[2], phys[3], phys[4]
    eps1, eps2, eps3, eps4 = feedback(ex, ey, ez, ep, zi, integral, gains)
    return m * (ref_z2 - eps3), -(Ixx / g) * (ref_y4 - eps2), (Iyy / g) * (ref_x4 - eps1), Izz * (ref_psi2 - eps4)


@nb.njit(**INLINE)
def input_law(e, ref, gains, phys, u):
    """:func:`law_inputs` for an error vector ``e`` (12,) and a reference ``ref`` (4, 5), into ``u``
    (no integral action)."""
    u[0], u[1], u[2], u[3] = law_inputs(
        (e[0], e[1], e[2], e[3]), (e[4], e[5], e[6], e[7]), (e[8], e[9]), (e[10], e[11]), (0.0, 0.0, 0.0, 0.0), OFF,
        ref[0, 4], ref[1, 4], ref[2, 2], ref[3, 2], gains, phys,
    )  # fmt: skip


@nb.njit(**INLINE)
def _atan2_jet(y0, y1, y2, x0, x1, x2):
    """atan2(y, x) and its first two time derivatives from those of y and x."""
    d = x0 * x0 + y0 * y0
    n = x0 * y1 - y0 * x1
    dn = x0 * y2 - y0 * x2
    dd = 2.0 * (x0 * x1 + y0 * y1)
    return math.atan2(y0, x0), n / d, (dn * d - n * dd) / (d * d)


@nb.njit(**INLINE)
def flat_reference(ref, phys, mix_inv, out):
    """The state and input that fly ``ref`` (4, 5) exactly on the Newton–Euler model (differential
    flatness, Mellinger & Kumar 2011): ``out[0:12]`` the reference state, ``out[12:16]`` the input
    u = (T − m g, τφ, τθ, τψ).

    Thrust m‖a + g e_z‖ along the body z axis; with b = Rz(−ψ)(a + g e_z) = ‖·‖ (sθ cφ, −sφ, cθ cφ)
    (thesis eq. 3), θ = atan2(b_x, b_z) and φ = atan2(−b_y, √(b_x² + b_z²)), differentiated
    twice through jerk and snap; torques by Euler's equation inverted, the rotors' gyroscopic
    term from the speeds the torques ask for (one fixed-point pass: I_M is 0.7 % of I_xx).
    """
    g, m, Ixx, Iyy, Izz, IM = phys[0], phys[1], phys[2], phys[3], phys[4], phys[5]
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
        w2 = mix_inv[i, 0] * thrust + mix_inv[i, 1] * tphi + mix_inv[i, 2] * tth + mix_inv[i, 3] * tpsi
        og += (1.0 if i % 2 == 0 else -1.0) * math.sqrt(max(w2, 0.0))
    tphi += IM * og * q
    tth -= IM * og * p
    for c in range(3):
        out[2 * c] = ref[c, 0]
        out[2 * c + 1] = ref[c, 1]
    out[6], out[7], out[8], out[9], out[10], out[11] = ph0, ph1, th0, th1, psi, dpsi
    out[12], out[13], out[14], out[15] = thrust - m * g, tphi, tth, tpsi


@nb.njit(**INLINE)
def control_input(s, ref, law, e, u, wk):
    """The controller of the nonlinear loop: the errors of state ``s`` against ``ref`` into ``e``
    (12,) and the input u = (T − m g, τφ, τθ, τψ) into ``u``, by the controller's own parameters
    (``law.cphys``). Hover feedforward: :func:`law_inputs`; flat feedforward: :func:`flat_input`
    (``wk`` (16,) holds its reference state and input). With an estimator (a state of 24 or 28
    numbers) the controller reads the estimate x̂ at its end instead of the state."""
    o = estimate_offset(s)
    if flat_if_on(s, o, ref, law, e, u, wk):
        return
    cp = law.cphys
    zi = integral_states(s, law.integral)
    errors_from_state(s, ref, cp[0], e, o)
    u[0], u[1], u[2], u[3] = law_inputs(
        (e[0], e[1], e[2], e[3]), (e[4], e[5], e[6], e[7]), (e[8], e[9]), (e[10], e[11]), zi, law.integral,
        ref[0, 4], ref[1, 4], ref[2, 2], ref[3, 2], law.gains, cp,
    )  # fmt: skip


def flat_if_on(s, o, ref, law, e, u, wk):  # pragma: no cover - compiled only through its overload below
    """With flat feedforward on: :func:`flat_input` and True; otherwise False (and no code)."""
    raise NotImplementedError


@overload(flat_if_on, inline="always")
def _flat_if_on(s, o, ref, law, e, u, wk):
    """Chosen by the type of ``law.flat`` when compiling: the default loop never compiles the
    flat feedforward (it would add seconds to a user's first flight)."""
    if not _on(law.types[law.fields.index("flat")]):
        return lambda s, o, ref, law, e, u, wk: False

    def on(s, o, ref, law, e, u, wk):
        flat_input(s, o, ref, law.cphys, law.mix_inv, law.gains, law.integral, e, u, wk)
        return True

    return on


@nb.njit(**JIT)
def flat_input(s, o, ref, cp, mix_inv, gains, integral, e, u, wk):
    """The input of :func:`flat_reference` (controller parameters ``cp``, its inverse mixer) plus
    the thesis's feedback on the errors from its state. A plain call: inlined into the four
    right-hand-side sites it made a first flat flight compile for 40 s (21 ms instead of 80 ms
    for fig14's 21 drones once compiled)."""
    g = cp[0]
    zi = integral_states(s, integral)
    flat_reference(ref, cp, mix_inv, wk)
    # the thesis's error states, about the flat reference state (equal to eqs. 31–34 at hover)
    e[0] = wk[0] - s[o + 0]
    e[1] = wk[1] - s[o + 1]
    e[2] = g * (wk[8] - s[o + 8])
    e[3] = g * (wk[9] - s[o + 9])
    e[4] = wk[2] - s[o + 2]
    e[5] = wk[3] - s[o + 3]
    e[6] = g * (s[o + 6] - wk[6])
    e[7] = g * (s[o + 7] - wk[7])
    e[8] = wk[4] - s[o + 4]
    e[9] = wk[5] - s[o + 5]
    e[10] = wk[10] - s[o + 10]
    e[11] = wk[11] - s[o + 11]
    eps1, eps2, eps3, eps4 = feedback(
        (e[0], e[1], e[2], e[3]), (e[4], e[5], e[6], e[7]), (e[8], e[9]), (e[10], e[11]), zi, integral, gains
    )
    m, Ixx, Iyy, Izz = cp[1], cp[2], cp[3], cp[4]
    u[0] = wk[12] - m * eps3
    u[1] = wk[13] + (Ixx / g) * eps2
    u[2] = wk[14] - (Iyy / g) * eps1
    u[3] = wk[15] - Izz * eps4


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
    T = mix[0, 0] * w2[0] + mix[0, 1] * w2[1] + mix[0, 2] * w2[2] + mix[0, 3] * w2[3]
    tphi = mix[1, 0] * w2[0] + mix[1, 1] * w2[1] + mix[1, 2] * w2[2] + mix[1, 3] * w2[3]
    tth = mix[2, 0] * w2[0] + mix[2, 1] * w2[1] + mix[2, 2] * w2[2] + mix[2, 3] * w2[3]
    tpsi = mix[3, 0] * w2[0] + mix[3, 1] * w2[1] + mix[3, 2] * w2[2] + mix[3, 3] * w2[3]
    om_gamma = math.sqrt(w2[0]) - math.sqrt(w2[1]) + math.sqrt(w2[2]) - math.sqrt(w2[3])
    phi, dphi, th, dth, psi, dpsi = s[6], s[7], s[8], s[9], s[10], s[11]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(th), math.sin(th)
    cp, sp = math.cos(psi), math.sin(psi)
    ds[0] = s[1]
    ds[2] = s[3]
    ds[4] = s[5]
    ds[6] = dphi
    ds[8] = dth
    ds[10] = dpsi
    ds[1], ds[3], ds[5], ds[7], ds[9], ds[11] = accelerations(T, tphi, tth, tpsi, om_gamma, cf, sf, ct, st, cp, sp, dphi, dth, dpsi, phys)


@nb.njit(**INLINE)
def accelerations(T, tphi, tth, tpsi, om_gamma, cf, sf, ct, st, cp, sp, dphi, dth, dpsi, phys):
    """The Newton–Euler model's accelerations (ẍ, ÿ, z̈, φ̈, θ̈, ψ̈) under thrust T, torques τ and the
    rotors' Ω_Γ, with the cosines and sines of φ, θ, ψ and their rates given: the one place the model's
    dynamics are written (``nonlinear_rhs`` and the lanes' right-hand side, ``_lanes._rhs``)."""
    g, m, Ixx, Iyy, Izz, IM = phys[0], phys[1], phys[2], phys[3], phys[4], phys[5]
    a = T / m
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
    return (a * (cp * st * cf + sp * sf), a * (sp * st * cf - cp * sf), a * ct * cf - g,
            v1 + sf * tt * v2 + cf * tt * v3, cf * v2 - sf * v3, (sf * v2 + cf * v3) / ct)  # fmt: skip


@nb.njit(**INLINE)
def estimate_offset(s):
    """Where the controller reads the state in ``s``: 0, or with an estimator (24 or 28 numbers)
    the estimate x̂ at its end (an index, not a copy: the default loop keeps its speed)."""
    ns = s.shape[0]
    return ns - 12 if ns >= 24 else 0


@nb.njit(**INLINE)
def estimator_rates(s, u, law, ds):
    """d x̂/dt of an estimate held at the end of ``s`` (24 or 28 numbers): the hover model with the
    design's drag, driven by the commanded input u."""
    o = s.shape[0] - 12
    cp, cd = law.cphys, law.cdrag
    g = cp[0]
    ds[o + 0] = s[o + 1]
    ds[o + 1] = g * s[o + 8] - cd[0] * s[o + 1]
    ds[o + 2] = s[o + 3]
    ds[o + 3] = -g * s[o + 6] - cd[1] * s[o + 3]
    ds[o + 4] = s[o + 5]
    ds[o + 5] = u[0] / cp[1] - cd[2] * s[o + 5]
    ds[o + 6] = s[o + 7]
    ds[o + 7] = u[1] / cp[2]
    ds[o + 8] = s[o + 9]
    ds[o + 9] = u[2] / cp[3]
    ds[o + 10] = s[o + 11]
    ds[o + 11] = u[3] / cp[4]


@nb.njit(**INLINE)
def measure(s, noise, m, j, law, res):
    """The estimator's correction at measurement m of drone j: x̂ += K (C s + v − C x̂), with the
    state ``s`` (24 or 28 numbers, the estimate last), the noise ``noise[m, j]``; ``res`` (≥ ny,) scratch."""
    o = s.shape[0] - 12
    idx, K = law.est_idx, law.est_gain
    ny = idx.shape[0]
    for r in range(ny):
        res[r] = s[idx[r]] + noise[m, j, r] - s[o + idx[r]]
    for i in range(12):
        acc = 0.0
        for r in range(ny):
            acc += K[i, r] * res[r]
        s[o + i] += acc


@nb.njit(**INLINE)
def closed_loop_rhs(s, ref, law, e, u, w2, wk, ds):
    """Controller + saturation + nonlinear model (+ the error integrals with integral action, + the
    estimate's prediction with an estimator); returns True where a rotor saturated."""
    control_input(s, ref, law, e, u, wk)
    rotor_command(u, law.cphys, law.mix_inv, w2)
    wmax2 = law.phys[6] * law.phys[6]
    sat = False
    for i in range(4):
        if w2[i] < 0.0:
            w2[i] = 0.0
            sat = True
        elif w2[i] > wmax2:
            w2[i] = wmax2
            sat = True
    nonlinear_rhs(s, w2, law.phys, law.mix, ds)
    drag = law.drag
    for c in range(3):  # translational drag −(D/m)(v − w); skipped without drag, so still air is the thesis's model bit for bit
        if drag[c] != 0.0:
            ds[2 * c + 1] -= drag[c] * (s[2 * c + 1] - ref[8, c])
    integral_rates(ds, e, law.integral)
    estimator_if_on(s, u, law, ds)
    return sat


def estimator_if_on(s, u, law, ds):  # pragma: no cover - compiled only through its overload below
    """The estimate's prediction (:func:`estimator_rates`) when ``law.est`` is ON; no code otherwise."""
    raise NotImplementedError


@overload(estimator_if_on, inline="always")
def _estimator_if_on(s, u, law, ds):
    """Chosen by the type of ``law.est`` when compiling: even never taken, a run-time branch to it
    made the default nonlinear loop 1.5x slower (fig14 35 ms instead of 23), so an estimator
    flight has a loop of its own."""
    if not _on(law.types[law.fields.index("est")]):
        return lambda s, u, law, ds: None
    return lambda s, u, law, ds: estimator_rates(s, u, law, ds)


@nb.njit(**INLINE)
def wind_into(refs, j, t, ref):
    """The wind drone j meets at absolute time ``t`` into ``ref[8, 0:3]``: zero in still air
    (inlined: a test and three stores), else :func:`wind_sample`."""
    if refs.wind.shape[0] < 2:
        ref[8, 0] = 0.0
        ref[8, 1] = 0.0
        ref[8, 2] = 0.0
    else:
        wind_sample(refs.wind, refs.wrate, j, t, ref)


@nb.njit(**JIT)
def wind_sample(wind, wrate, j, t, ref):
    """Linear between the samples of ``wind`` (n_t, n, 3) at ``wrate`` Hz, held beyond its ends
    (a plain call: inlined into the loop's five reference sites it cost a first flight 6 s of compiling)."""
    k, f = wind_place(t * wrate, wind.shape[0] - 1)
    for c in range(3):
        ref[8, c] = wind[k, j, c] + f * (wind[k + 1, j, c] - wind[k, j, c])


@nb.njit(**INLINE)
def wind_place(x, last):
    """The wind sample k and fraction f of the way to k + 1 at x samples (of 0 … ``last``), held
    beyond the ends: ``wind_sample``'s and the lanes' (``_lanes._wind_at``)."""
    if x <= 0.0:
        return 0, 0.0
    if x >= last:
        return last - 1, 1.0
    k = int(x)
    return k, x - k
