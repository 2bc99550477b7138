"""The wakes each drone of a coupled flight stands in, between two steps (numba).

The model is ``quadcore.downwash``'s (a turbulent round jet under each drone, cut off beyond
``DEPTH`` B d deep and ``WIDTH`` half-widths wide): :func:`jet` is its one formula, used by both
searches here.

- :func:`lane_wakes`: the drones of one block (at most ``layout.LANES``), all pairs, inside the
  nonlinear loop (``engine.nonlinear.fly``), for flights whose every run fits in a block.
- :func:`receive`: the wakes at some of a flight's drones (a thread's chunk) from all of them,
  any size, before each step of a stepwise flight (called by the loop), by a neighbour search: the
  drones sorted by their cell of a grid of cubes as wide as a wake reaches (insertion sort from
  the last step's order: nearly linear, as they move little; a hash table finds a column's run of
  cells), each receiver looking at the nine columns of cells around its own, from its own cell up
  to the highest whose wakes reach it. Each thread sorts all the drones for itself (~20 µs for
  1,000) and sums the wakes at its own: the threads meet only once a step, after it.
  :func:`wakes` is it for every drone of a flight (tests, benchmarks).
- :func:`wake_field`: the linear model's wakes, at the references on every sample.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba.core import types

from ..downwash import B_DECAY, DEPTH, S_SPREAD, WIDTH
from ..layout import LANES, P_DRAG, P_K, P_RADIUS, P_RHO, VZ, W_GE, W_W, X, Y, Z
from .lanes import B1, F1, F2, I1, INLINE, JIT, LEAF, I
from .leaves import Leaf

L = LANES
LN2 = math.log(2.0)
STOPPED = -(1 << 62)  # the key of a stopped drone: before every cell
EMPTY = -(1 << 62)  # an empty slot of the columns' table
AT_ROWS = 5  # the sources' rows of :func:`receive`: x, y, z, thrust, alive


@nb.njit(**INLINE)
def geometry(rotor_radius, air_density):
    """The rotors' disk area A = 4πR², the jet's virtual origin B d (m) and reach: the deepest a
    wake goes (m) and its widest there (m); the factor of √T that gives the jet's exit speed 2 v_i."""
    area = 4.0 * math.pi * rotor_radius * rotor_radius
    bd = B_DECAY * math.sqrt(2.0 * area / math.pi)
    deepest = DEPTH * bd
    return bd, deepest, WIDTH * S_SPREAD * (deepest + bd), 2.0 / math.sqrt(2.0 * air_density * area)


@nb.njit(**INLINE)
def jet(uj, bd, depth, r2):
    """The downward speed (m/s) of a jet of exit speed ``uj`` at ``depth`` m below its drone and
    r² = ``r2`` m² off its axis; 0 above it and past the cut-off."""
    if depth <= 0.0 or depth > DEPTH * bd:
        return 0.0
    x = depth + bd
    half = S_SPREAD * x
    if r2 > WIDTH * WIDTH * half * half:
        return 0.0
    return uj * bd / x * math.exp(-LN2 * r2 / (half * half))


@nb.njit(**INLINE)
def thrust(kt, WK, q):
    """The thrust (N) lane q's rotors give, the source of its wake: k_T Σω² (``WK`` rows ``W_W``,
    as the last right-hand side left them) times the ground's factor (row ``W_GE``)."""
    W, GE = W_W * L, W_GE * L
    return kt * (WK[W + q] + WK[W + L + q] + WK[W + 2 * L + q] + WK[W + 3 * L + q]) * WK[GE + q]


@nb.njit(**LEAF)
def lane_wakes(w, group, alive, S, P, WK, WAKE, F):
    """``WAKE`` (3 rows): the wakes each of lanes 0 … w − 1 stands in, from the lanes' state ``S``
    and thrust (the scratch's ω² rows ``W_W`` and ground factor ``W_GE``, as the last right-hand
    side left them); a wake reaches the drones of its own run only (lanes of ``group`` drones in
    turn: the block holds whole runs). The
    rate ``F`` at ``S`` (the step's first stage) is corrected for the change: the air acts through
    drag alone, so its vertical acceleration changes by (D_z/m) Δw_z (``physics.drag``)."""
    bd, _deepest, _reach, exit_speed = geometry(P[P_RADIUS], P[P_RHO])
    kt = P[P_K]
    for q in range(w):
        F[VZ * L + q] -= P[P_DRAG + 2] * WAKE[2 * L + q]
        WAKE[2 * L + q] = 0.0
    for r0 in range(0, w, group):  # the block's runs (whole runs of group drones: ``nonlinear.fly``)
        for i in range(r0, r0 + group):  # the source
            T = thrust(kt, WK, i)
            if not alive[i] or T <= 0.0:
                continue
            uj = exit_speed * math.sqrt(T)
            xi, yi, zi = S[X * L + i], S[Y * L + i], S[Z * L + i]
            for j in range(r0, r0 + group):
                if j != i:
                    dx, dy = S[X * L + j] - xi, S[Y * L + j] - yi
                    u = jet(uj, bd, zi - S[Z * L + j], dx * dx + dy * dy)
                    WAKE[2 * L + j] += u * u
    for q in range(w):  # the wakes' sum of squares (``downwash``)
        WAKE[2 * L + q] = -math.sqrt(WAKE[2 * L + q])
        F[VZ * L + q] += P[P_DRAG + 2] * WAKE[2 * L + q]


LANE_WAKES = Leaf(lane_wakes, types.void(I, I, B1, F1, F1, F1, F1, F1))
""":func:`lane_wakes` as the nonlinear loop calls it (``leaves``)."""


@nb.njit(**JIT)
def wakes(S, T, alive, rotor_radius, air_density, group, order, out, F, drag_z):
    """``out`` (n, 3): the air velocity of the wakes each drone stands in, from the drones' states
    ``S`` (≥ 5, n; positions in rows X, Y, Z), thrusts ``T`` (n,) N and ``alive`` (n,) (a stopped
    drone has no wake). The drones are flights of ``group`` drones each (the runs of a flight, in
    turn), a wake reaching the drones of its own flight only; ``order`` (n,) each group's drones
    by cell (indices within the group), kept from call to call. The rates ``F`` (≥ 6, n) at ``S``
    are corrected for the change of ``out`` as :func:`lane_wakes` does (``drag_z`` = D_z/m, 1/s)."""
    n = S.shape[1]
    at = np.empty((AT_ROWS, n))
    for j in range(n):
        at[0, j], at[1, j], at[2, j], at[3, j], at[4, j] = S[X, j], S[Y, j], S[Z, j], T[j], alive[j]
    receive(at, group, np.int64(0), n, rotor_radius, air_density, order, out, F, drag_z)  # (not the literal 0: a second compile)


@nb.njit(**LEAF)
def receive(at, group, j0, j1, rotor_radius, air_density, order, out, F, drag_z):
    """``out[j]`` for the receivers j0 … j1 − 1: the air of the wakes each stands in, from the
    sources ``at`` (``AT_ROWS``, n: x, y, z (m), thrust (N), alive (1.0 or 0.0)) of its own run of
    ``group`` drones; ``order`` (n,) each run's drones by cell, kept from call to call by its one
    caller. ``F`` (≥ 6, n) is corrected for the change of ``out`` (``drag_z`` = D_z/m, 1/s). Only
    rows j0 … j1 − 1 of ``out``, ``F`` and the runs' ``order`` are written: threads flying other
    drones of the same runs (with their own ``order``) may call it at once."""
    for j in range(j0, j1):
        F[VZ, j] -= drag_z * out[j, 2]
        out[j, 0] = out[j, 1] = 0.0  # (the wakes are taken vertical)
    for g0 in range(j0 // group * group, j1, group):  # the runs the receivers are in
        g1 = g0 + group
        _receive(at[:, g0:g1], max(j0, g0) - g0, min(j1, g1) - g0, rotor_radius, air_density, order[g0:g1], out[g0:g1])
    for j in range(j0, j1):
        F[VZ, j] += drag_z * out[j, 2]


RECEIVE = Leaf(receive, types.void(F2, I, I, I, types.float64, types.float64, I1, F2, F2, types.float64))
""":func:`receive` as the nonlinear loop calls it between the steps of a stepwise flight (``leaves``)."""


@nb.njit(**INLINE)
def _slot(table, col):
    """The slot of column ``col`` in the open-addressed ``table`` (its own, or the empty one where it would go)."""
    mask = table.shape[0] - 1
    h = (col * 0x9E3779B97F4A7C1 >> 17) & mask
    while table[h] != col and table[h] != EMPTY:
        h = (h + 1) & mask
    return h


@nb.njit(**INLINE)
def _receive(at, q0, q1, rotor_radius, air_density, order, out):
    """The wakes of one run at its receivers q0 … q1 − 1 (see :func:`receive`): the run's drones
    sorted by their cell of a grid of cubes as wide as a wake reaches, and each receiver summing
    the squares of the wakes of the drones in the nine columns around it, from its own cell up to
    the highest cell whose wake reaches it."""
    n = at.shape[1]
    bd, deepest, reach, exit_speed = geometry(rotor_radius, air_density)
    lo = np.full(3, np.inf)
    for j in range(n):
        if at[4, j] != 0.0:
            for c in range(3):
                lo[c] = min(lo[c], at[c, j])
    cell = np.zeros((n, 3), dtype=np.int64)
    sy, sz = 2, 1
    for j in range(n):  # each drone's cell of a grid of cubes as wide as a wake reaches
        if at[4, j] != 0.0:
            for c in range(3):
                cell[j, c] = int((at[c, j] - lo[c]) / reach)
            sy, sz = max(sy, cell[j, 1] + 2), max(sz, cell[j, 2] + 1)
    key = np.empty(n, dtype=np.int64)  # by column (x, then y), then height
    for j in range(n):
        key[j] = (cell[j, 0] * sy + cell[j, 1]) * sz + cell[j, 2] if at[4, j] != 0.0 else STOPPED  # a stopped drone neither gives nor meets a wake
    for a in range(1, n):  # insertion sort by key
        v = order[a]
        b = a - 1
        while b >= 0 and key[order[b]] > key[v]:
            order[b + 1] = order[b]
            b -= 1
        order[b + 1] = v
    # the sources in sorted order (the scans read them in turn), and where each column's run starts and ends
    cz, sx, sy_, sz_, su = np.empty(n, dtype=np.int64), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    size = 16
    while size < 2 * n:
        size *= 2
    table, start, end = np.full(size, EMPTY), np.zeros(size, dtype=np.int64), np.zeros(size, dtype=np.int64)
    for a in range(n):
        j = order[a]
        cz[a], sx[a], sy_[a], sz_[a] = cell[j, 2], at[0, j], at[1, j], at[2, j]
        su[a] = exit_speed * math.sqrt(at[3, j]) if at[3, j] > 0.0 else 0.0  # the jet's exit speed (none without thrust)
        if key[j] != STOPPED:
            h = _slot(table, key[j] // sz)
            if table[h] == EMPTY:
                table[h], start[h] = key[j] // sz, a
            end[h] = a + 1
    for j in range(q0, q1):
        out[j, 2] = -0.0  # (a stopped receiver: in no wake)
    ranges = np.zeros((9, 2), dtype=np.int64)  # the nine columns around the receivers' column: where their drones start and end
    last = EMPTY
    for r in range(n):  # the receivers, in sorted order: a column's receivers share its neighbours
        j = order[r]
        if j < q0 or j >= q1 or key[j] == STOPPED:
            continue
        if key[j] // sz != last:
            last = key[j] // sz
            for c in range(9):
                h = _slot(table, (cell[j, 0] - 1 + c // 3) * sy + cell[j, 1] - 1 + c % 3)
                ranges[c, 0], ranges[c, 1] = (start[h], end[h]) if table[h] != EMPTY else (0, 0)
        xj, yj, zj = at[0, j], at[1, j], at[2, j]
        z_lo, z_hi = cell[j, 2], int((zj + deepest - lo[2]) / reach)  # the cells whose wakes may reach it
        acc = 0.0
        for c in range(9):
            for a in range(ranges[c, 0], ranges[c, 1]):
                if cz[a] > z_hi:
                    break
                if cz[a] >= z_lo:
                    dx, dy = xj - sx[a], yj - sy_[a]
                    u = jet(su[a], bd, sz_[a] - zj, dx * dx + dy * dy)  # 0 for the receiver itself (depth 0)
                    acc += u * u
        out[j, 2] = -math.sqrt(acc)  # the wakes' sum of squares (``downwash``)


@nb.njit(**JIT)
def wake_field(pos, thrust, rotor_radius, air_density, group, out, receive):
    """``out`` (n_t, n, 3): the wakes of :func:`wakes` at every sample of the positions ``pos``
    (n_t, n, 3), every drone giving the thrust ``thrust`` N (the linear model's: its references at
    the hover thrust); ``receive`` is ``RECEIVE`` (the nonlinear loop's leaf, handed in so that
    :func:`receive` compiles once, not also linked in here)."""
    n = pos.shape[1]
    at, F = np.empty((AT_ROWS, n)), np.zeros((VZ + 1, n))
    at[3, :], at[4, :] = thrust, 1.0
    order = np.empty(n, dtype=np.int64)
    for g0 in range(0, n, group):
        for i in range(g0, min(g0 + group, n)):
            order[i] = i - g0
    for k in range(pos.shape[0]):
        for j in range(n):
            at[0, j], at[1, j], at[2, j] = pos[k, j, 0], pos[k, j, 1], pos[k, j, 2]
        receive(at, group, np.int64(0), n, rotor_radius, air_density, order, out[k], F, 0.0)
