"""Compiled measures of a whole flight: each drone's tracking error, and the closest pair."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba.core import types

from .lanes import F2, F3, I1, INLINE, JIT, F, I
from .leaves import Leaf


@nb.njit(**JIT)
def error_norms(ref, pos, out):
    """out[k, j] = ‖ref[k, j] − pos[k, j]‖ in one pass (numpy's norm makes three temporaries)."""
    for k in range(ref.shape[0]):
        for j in range(ref.shape[1]):
            dx = ref[k, j, 0] - pos[k, j, 0]
            dy = ref[k, j, 1] - pos[k, j, 1]
            dz = ref[k, j, 2] - pos[k, j, 2]
            out[k, j] = math.sqrt(dx * dx + dy * dy + dz * dz)


SORT_MOVES = 4  # moves a drone in a sample's insertion sort past which the rest of it is a merge sort


@nb.njit(**INLINE)
def merge_sort(order, keys, order_2, keys_2):
    """``order`` (n,) sorted by ``keys`` (n, the key of each entry of ``order``, finite), stable: of
    equal keys the one first in ``order`` stays first (the order an insertion sort gives);
    ``order_2``, ``keys_2`` scratch. Bottom-up, n log₂ n moves."""
    n = order.shape[0]
    width = 1
    flipped = False  # the sorted runs are in the scratch arrays
    while width < n:
        src_o, src_k = (order_2, keys_2) if flipped else (order, keys)
        dst_o, dst_k = (order, keys) if flipped else (order_2, keys_2)
        for lo in range(0, n, 2 * width):
            mid, hi = min(lo + width, n), min(lo + 2 * width, n)
            i, j = lo, mid
            for t in range(lo, hi):
                if j < hi and (i >= mid or src_k[j] < src_k[i]):  # (strictly less: equal keys keep their order)
                    dst_o[t], dst_k[t] = src_o[j], src_k[j]
                    j += 1
                else:
                    dst_o[t], dst_k[t] = src_o[i], src_k[i]
                    i += 1
        flipped = not flipped
        width *= 2
    if flipped:
        for i in range(n):
            order[i], keys[i] = order_2[i], keys_2[i]


@nb.njit(**JIT)
def min_separation(pos, n_valid, safety, close):
    """Closest pair over samples 0..n_valid−1: returns (distance m, sample, i, j).

    At each sample the drones are kept sorted along one axis, the one they spread most along at
    sample 0 (x of a V, y or z of a show's wall of drones; insertion sort from the previous order,
    nearly linear, finished by a merge sort where the order changed much: a turning formation),
    and swept forward within the best distance so far for the minimum and, for
    a drone not yet flagged, within ``safety`` too; a pair within ``safety`` flags both drones.
    Only once the best distance is below ``safety`` (some pair has been too close) does an
    unflagged drone also look back within ``safety``: a safe formation's pairs are each met once.
    ``close`` (n,) gets the first sample at which each drone came within ``safety`` m of another
    (−1 if never). A flagged drone costs only the minimum's sweep, so dense formations stay near
    O(n) per sample.
    """
    n = pos.shape[1]
    best = np.inf
    best2 = np.inf
    bk, bi, bj = -1, -1, -1
    for i in range(n):
        close[i] = -1
    if n < 2 or n_valid < 1:
        return best, bk, bi, bj
    s2 = safety * safety
    a0 = 0  # the sweep's axis
    spread = np.zeros(3)
    for c in range(3):
        lo, hi = np.inf, -np.inf
        for i in range(n):
            lo, hi = min(lo, pos[0, i, c]), max(hi, pos[0, i, c])
        spread[c] = hi - lo
    if spread[1] > spread[0] and spread[1] >= spread[2]:
        a0 = 1
    elif spread[2] > spread[0] and spread[2] > spread[1]:
        a0 = 2
    order = np.empty(n, dtype=np.int64)  # sorted by x at sample 0 by the insertion sort below (np.argsort costs 1.5 s
    for i in range(n):  # to compile, np.arange 0.2 s)
        order[i] = i
    keys, order_2, keys_2 = np.empty(n), np.empty(n, dtype=np.int64), np.empty(n)  # (the merge sort's)
    sx, sy, sz = np.empty(n), np.empty(n), np.empty(n)  # sample k's positions in that order (the sweeps read them in turn)
    for k in range(n_valid):
        moves, merged = 0, False
        for a in range(1, n):  # insertion sort by x at sample k
            v = order[a]
            x = pos[k, v, a0]
            b = a - 1
            while b >= 0 and pos[k, order[b], a0] > x:
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = v
            moves += a - 1 - b
            if moves > SORT_MOVES * n and not merged:  # the order changed much since the last sample (a
                merged = True  # formation turning): the rest by a merge sort, the same order (both are stable)
                finite = True
                for i in range(n):
                    keys[i] = pos[k, order[i], a0]
                    finite = finite and math.isfinite(keys[i])
                if finite:
                    merge_sort(order, keys, order_2, keys_2)
                    break
        for a in range(n):
            sx[a], sy[a], sz[a] = pos[k, order[a], 0], pos[k, order[a], 1], pos[k, order[a], 2]
        sa_axis = sx if a0 == 0 else sy if a0 == 1 else sz
        for a in range(n):
            ia = order[a]
            xa, ya, za, sa = sx[a], sy[a], sz[a], sa_axis[a]
            # forward: within the best distance so far (the minimum) and, while this drone is not
            # flagged, within ``safety`` too (a pair met there flags both drones)
            for b in range(a + 1, n):
                gap = sa_axis[b] - sa
                if gap >= best and (gap > safety or close[ia] >= 0):
                    break
                dx = sx[b] - xa
                dy = sy[b] - ya
                dz = sz[b] - za
                d2 = dx * dx + dy * dy + dz * dz
                if d2 < best2:  # (squared: a square root only where the best improves)
                    best2 = d2
                    best = math.sqrt(d2)
                    bk = k
                    ib = order[b]
                    bi = min(ia, ib)
                    bj = max(ia, ib)
                if d2 < s2:
                    ib = order[b]
                    if close[ia] < 0:
                        close[ia] = k
                    if close[ib] < 0:
                        close[ib] = k
            # backward: a drone behind this one within ``safety`` met it in its own forward sweep,
            # unless that one was flagged and the best distance had fallen below ``safety``
            if close[ia] >= 0 or best >= safety:
                continue
            b = a - 1
            while b >= 0 and close[ia] < 0:
                if sa - sa_axis[b] > safety:
                    break
                dx = sx[b] - xa
                dy = sy[b] - ya
                dz = sz[b] - za
                if dx * dx + dy * dy + dz * dz < s2:
                    close[ia] = k
                b -= 1
    return best, bk, bi, bj


MEASURES = (Leaf(min_separation, types.Tuple((F, I, I, I))(F3, I, F, I1)), Leaf(error_norms, types.void(F3, F3, F2)))
"""Both measures for the arrays a flight gives them (called from Python, compiled like the loops'
leaves: on a first start possibly in the helper, ``leaves.compile_beside``)."""


def compile_measures() -> None:
    """Compile (or load from the cache) both measures."""
    for leaf in MEASURES:
        leaf.compile()
