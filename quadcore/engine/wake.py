"""The wakes each drone of a coupled flight stands in, between two steps (numba).

The model is ``quadcore.downwash``'s (a turbulent round jet under each drone, cut off beyond
``DEPTH`` B d deep and ``WIDTH`` half-widths wide): :func:`jet` is its one formula, used by both
searches here.

- :func:`lane_wakes`: the drones of one block (at most ``layout.LANES``), all pairs, inside the
  nonlinear loop (``engine.nonlinear.fly``), for flights whose every run fits in a block.
- :func:`wakes`: a whole flight of any size between two calls of the loop, by a neighbour search:
  the drones sorted by their cell of a grid of cubes as wide as a wake reaches (insertion sort
  from the last step's order: nearly linear, as they move little; a hash table finds a column's
  run of cells), each source looking at the nine columns of cells around it, from its own cell
  down to the deepest its wake reaches.
- :func:`wake_field`: the linear model's wakes, at the references on every sample.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..downwash import B_DECAY, DEPTH, S_SPREAD, WIDTH
from ..layout import LANES, P_DRAG, P_K, P_RADIUS, P_RHO, VZ, W_GE, W_W, X, Y, Z
from .lanes import INLINE, JIT, LEAF

L = LANES
LN2 = math.log(2.0)
STOPPED = -(1 << 62)  # the key of a stopped drone: before every cell
EMPTY = -(1 << 62)  # an empty slot of the columns' table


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
    W, GE = W_W * L, W_GE * L
    for q in range(w):
        F[VZ * L + q] -= P[P_DRAG + 2] * WAKE[2 * L + q]
        WAKE[2 * L + q] = 0.0
    for r0 in range(0, w, group):  # the block's runs (whole runs of group drones: ``nonlinear.fly``)
        for i in range(r0, r0 + group):  # the source
            T = kt * (WK[W + i] + WK[W + L + i] + WK[W + 2 * L + i] + WK[W + 3 * L + i]) * WK[GE + i]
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


@nb.njit(**JIT)
def wakes(S, T, alive, rotor_radius, air_density, group, order, out, F, drag_z):
    """``out`` (n, 3): the air velocity of the wakes each drone stands in, from the drones' states
    ``S`` (≥ 5, n; positions in rows X, Y, Z), thrusts ``T`` (n,) N and ``alive`` (n,) (a stopped
    drone has no wake). The drones are flights of ``group`` drones each (the runs of a flight, in
    turn), a wake reaching the drones of its own flight only; ``order`` (n,) each group's drones
    by cell (indices within the group), kept from call to call. The rates ``F`` (≥ 6, n) at ``S``
    are corrected for the change of ``out`` as :func:`lane_wakes` does (``drag_z`` = D_z/m, 1/s)."""
    n = S.shape[1]
    for j in range(n):
        F[VZ, j] -= drag_z * out[j, 2]
    out[:, :] = 0.0
    for g0 in range(0, n, group):
        _wakes(S[:, g0 : g0 + group], T[g0 : g0 + group], alive[g0 : g0 + group], rotor_radius, air_density,
               order[g0 : g0 + group], out[g0 : g0 + group])  # fmt: skip
    for j in range(n):
        F[VZ, j] += drag_z * out[j, 2]


@nb.njit(**INLINE)
def _slot(table, col):
    """The slot of column ``col`` in the open-addressed ``table`` (its own, or the empty one where it would go)."""
    mask = table.shape[0] - 1
    h = (col * 0x9E3779B97F4A7C1 >> 17) & mask
    while table[h] != col and table[h] != EMPTY:
        h = (h + 1) & mask
    return h


@nb.njit(**JIT)
def _wakes(S, T, alive, rotor_radius, air_density, order, out):
    n = S.shape[1]
    bd, deepest, reach, exit_speed = geometry(rotor_radius, air_density)
    lo = np.full(3, np.inf)
    for j in range(n):
        if alive[j] != 0.0:
            for c in range(3):
                lo[c] = min(lo[c], S[X + 2 * c, j])
    cell = np.zeros((n, 3), dtype=np.int64)
    sy, sz = 2, 1
    for j in range(n):  # each drone's cell of a grid of cubes as wide as a wake reaches
        if alive[j] != 0.0:
            for c in range(3):
                cell[j, c] = int((S[X + 2 * c, j] - lo[c]) / reach)
            sy, sz = max(sy, cell[j, 1] + 2), max(sz, cell[j, 2] + 1)
    key = np.empty(n, dtype=np.int64)  # by column (x, then y), then height
    for j in range(n):
        key[j] = (cell[j, 0] * sy + cell[j, 1]) * sz + cell[j, 2] if alive[j] != 0.0 else STOPPED  # a stopped drone neither gives nor meets a wake
    for a in range(1, n):  # insertion sort by key
        v = order[a]
        b = a - 1
        while b >= 0 and key[order[b]] > key[v]:
            order[b + 1] = order[b]
            b -= 1
        order[b + 1] = v
    # the drones in sorted order (the scans read them in turn), and where each column's run starts and ends
    cz, sx, sy_, sz_ = np.empty(n, dtype=np.int64), np.empty(n), np.empty(n), np.empty(n)
    size = 16
    while size < 2 * n:
        size *= 2
    table, start, end = np.full(size, EMPTY), np.zeros(size, dtype=np.int64), np.zeros(size, dtype=np.int64)
    for a in range(n):
        j = order[a]
        cz[a], sx[a], sy_[a], sz_[a] = cell[j, 2], S[X, j], S[Y, j], S[Z, j]
        if key[j] != STOPPED:
            h = _slot(table, key[j] // sz)
            if table[h] == EMPTY:
                table[h], start[h] = key[j] // sz, a
            end[h] = a + 1
    acc = np.zeros(n)  # the sum of squares, in sorted order
    for i in range(n):  # the source
        if alive[i] == 0.0 or T[i] <= 0.0:
            continue
        uj = exit_speed * math.sqrt(T[i])
        xi, yi, zi = S[X, i], S[Y, i], S[Z, i]
        z_lo, z_hi = int((zi - deepest - lo[2]) / reach), cell[i, 2]  # the cells its wake reaches, from the lowest to its own
        for cx in range(cell[i, 0] - 1, cell[i, 0] + 2):  # the nine columns around it
            for cy in range(cell[i, 1] - 1, cell[i, 1] + 2):
                h = _slot(table, cx * sy + cy)
                if table[h] == EMPTY:
                    continue
                for a in range(start[h], end[h]):
                    if cz[a] > z_hi:
                        break
                    if cz[a] >= z_lo:
                        dx, dy = sx[a] - xi, sy_[a] - yi
                        u = jet(uj, bd, zi - sz_[a], dx * dx + dy * dy)  # 0 for the source itself (depth 0)
                        acc[a] += u * u
    for a in range(n):
        out[order[a], 2] = acc[a]
    for j in range(n):  # the wakes' sum of squares (``downwash``)
        out[j, 2] = -math.sqrt(out[j, 2])


@nb.njit(**JIT)
def wake_field(pos, thrust, rotor_radius, air_density, group, out):
    """``out`` (n_t, n, 3): the wakes of :func:`wakes` at every sample of the positions ``pos``
    (n_t, n, 3), every drone giving the thrust ``thrust`` N (the linear model's: its references at
    the hover thrust)."""
    n = pos.shape[1]
    S, F = np.zeros((VZ + 1, n)), np.zeros((VZ + 1, n))
    T = np.full(n, thrust)
    alive = np.ones(n)
    order = np.empty(n, dtype=np.int64)
    for g0 in range(0, n, group):
        for i in range(g0, min(g0 + group, n)):
            order[i] = i - g0
    for k in range(pos.shape[0]):
        for j in range(n):
            S[X, j], S[Y, j], S[Z, j] = pos[k, j, 0], pos[k, j, 1], pos[k, j, 2]
        wakes(S, T, alive, rotor_radius, air_density, group, order, out[k], F, 0.0)
