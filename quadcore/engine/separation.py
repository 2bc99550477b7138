"""Compiled measures of a whole flight: each drone's tracking error, and the closest pair."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba.core import types

from .lanes import F2, F3, I1, INLINE, JIT, F, I
from .leaves import PythonLeaf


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


@nb.njit(**INLINE)
def _start(pos, close):
    """The sweeps' axis (the one the drones spread most along at sample 0: x of a V, y or z of a
    show's wall of drones) and the strips' (the next); ``close`` set to −1."""
    n = pos.shape[1]
    for i in range(n):
        close[i] = -1
    spread = np.zeros(3)
    for c in range(3):
        lo, hi = np.inf, -np.inf
        for i in range(n):
            lo, hi = min(lo, pos[0, i, c]), max(hi, pos[0, i, c])
        spread[c] = hi - lo
    a0 = 0
    if spread[1] > spread[0] and spread[1] >= spread[2]:
        a0 = 1
    elif spread[2] > spread[0] and spread[2] > spread[1]:
        a0 = 2
    a1 = (a0 + 1) % 3 if spread[(a0 + 1) % 3] >= spread[(a0 + 2) % 3] else (a0 + 2) % 3
    return a0, a1


@nb.njit(**INLINE)
def _order(pos, k, a0, order, keys, order_2, keys_2, sx, sy, sz):
    """``order`` (the drones, sorted along axis ``a0`` at the last sample) sorted at sample k by an
    insertion sort, nearly linear, finished by a merge sort where the order changed much (a
    formation turning; both are stable: the same order); their positions in that order into
    ``sx``, ``sy``, ``sz`` (the sweeps read them in turn)."""
    n = order.shape[0]
    moves, merged = 0, False
    for a in range(1, n):
        v = order[a]
        x = pos[k, v, a0]
        b = a - 1
        while b >= 0 and pos[k, order[b], a0] > x:
            order[b + 1] = order[b]
            b -= 1
        order[b + 1] = v
        moves += a - 1 - b
        if moves > SORT_MOVES * n and not merged:
            merged = True
            finite = True
            for i in range(n):
                keys[i] = pos[k, order[i], a0]
                finite = finite and math.isfinite(keys[i])
            if finite:
                merge_sort(order, keys, order_2, keys_2)
                break
    for a in range(n):
        sx[a], sy[a], sz[a] = pos[k, order[a], 0], pos[k, order[a], 1], pos[k, order[a], 2]


@nb.njit(**JIT)
def plain_sweep(pos, n_valid, safety, close):
    """Closest pair over samples 0..n_valid−1: returns (distance m, sample, i, j), i < j; of pairs
    equally close, the first met (least sample, then least place in the sweep's order, then the
    partner's least place).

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

    (Its first lines are :func:`_start` and :func:`_order` written out, and its pairs are met as
    in :func:`strip_sweep`: inlined here, the two made the measures' compile 1-1.6 s longer at
    every first start. tests/test_simulate.py holds the two sweeps' results equal.)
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


STRIP_WINDOW = 4.0  # drones within the sweep's reach along its axis, on average, past which a sample is swept by strips
STRIP_DRONES = 256  # drones from which a flight's check may be :func:`strip_sweep` (compiled when first needed)


@nb.njit(**JIT)
def strip_sweep(pos, n_valid, safety, close):
    """:func:`plain_sweep`'s result, where many drones share a stretch of the sweep's axis as wide
    as its reach (a wall's columns: more than ``STRIP_WINDOW`` on average) in fewer steps: the
    drones binned by a second axis into strips as wide as the reach (the best distance so far, or
    ``safety`` if larger), each drone sweeps (in the same order) only its own strip and the two
    beside it, where every drone within reach is, in the order (the three strips' places merged).
    Samples where that does not pay (or a position is not finite) are swept as one strip: the
    plain sweep, at 1.7-2.8× its cost (the bins and the merge's steps)."""
    n = pos.shape[1]
    best, best2, bk, bi, bj = np.inf, np.inf, -1, -1, -1
    a0, a1 = _start(pos, close)
    if n < 2 or n_valid < 1:
        return best, bk, bi, bj
    s2 = safety * safety
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[i] = i
    keys, order_2, keys_2 = np.empty(n), np.empty(n, dtype=np.int64), np.empty(n)
    sx, sy, sz = np.empty(n), np.empty(n), np.empty(n)
    sa_axis = sx if a0 == 0 else sy if a0 == 1 else sz  # (the sorted positions along the sweep's axis, and the strips')
    s1 = sx if a1 == 0 else sy if a1 == 1 else sz
    strip, member = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)  # each place's strip; the places, strip by strip
    first, done = np.empty(n + 1, dtype=np.int64), np.empty(n, dtype=np.int64)  # where each strip starts in ``member``; its next
    for k in range(n_valid):
        _order(pos, k, a0, order, keys, order_2, keys_2, sx, sy, sz)
        # the strips: as wide as the reach, where that pays (else one strip: the whole order)
        reach, lo, width, n_strips = max(best, safety), 0.0, 1.0, 1
        if 0.0 < reach < np.inf and n * reach > STRIP_WINDOW * (sa_axis[n - 1] - sa_axis[0]):
            lo, hi, finite = np.inf, -np.inf, True
            for a in range(n):
                lo, hi = min(lo, s1[a]), max(hi, s1[a])
                finite = finite and math.isfinite(sx[a]) and math.isfinite(sy[a]) and math.isfinite(sz[a])
            width = reach * (1.0 + 1e-7)  # (two drones within ``reach`` along it are in strips side by side)
            if finite and 2.0 <= (hi - lo) / width < n:
                n_strips = int((hi - lo) / width) + 1
        for t in range(n_strips + 1):
            first[t] = 0
        for a in range(n):
            strip[a] = 0 if n_strips == 1 else int((s1[a] - lo) / width)
            first[strip[a] + 1] += 1
        for t in range(n_strips):
            first[t + 1] += first[t]
            done[t] = first[t]
        for a in range(n):  # (each strip's places in the order's order)
            member[done[strip[a]]] = a
            done[strip[a]] += 1
        for t in range(n_strips):
            done[t] = first[t]
        for a in range(n):
            ia = order[a]
            xa, ya, za, sa = sx[a], sy[a], sz[a], sa_axis[a]
            s = strip[a]  # (``done[t]``: where strip t's places after this one start)
            # :func:`plain_sweep`'s forward and backward sweeps, over the places of the three strips
            # merged in the order (the least, or the greatest, of their next places in turn)
            p0, e0 = (done[s - 1], first[s]) if s > 0 else (0, 0)
            p1, e1 = done[s] + 1, first[s + 1]
            p2, e2 = (done[s + 1], first[s + 2]) if s + 1 < n_strips else (0, 0)
            while True:
                b = n
                if p0 < e0:
                    b = member[p0]
                if p1 < e1 and member[p1] < b:
                    b = member[p1]
                if p2 < e2 and member[p2] < b:
                    b = member[p2]
                if b == n:
                    break
                if p0 < e0 and member[p0] == b:
                    p0 += 1
                elif p1 < e1 and member[p1] == b:
                    p1 += 1
                else:
                    p2 += 1
                gap = sa_axis[b] - sa
                if gap >= best and (gap > safety or close[ia] >= 0):
                    break
                dx = sx[b] - xa
                dy = sy[b] - ya
                dz = sz[b] - za
                d2 = dx * dx + dy * dy + dz * dz
                if d2 < best2:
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
            if close[ia] < 0 and best < safety:
                p0, e0 = (done[s - 1] - 1, first[s - 1]) if s > 0 else (-1, 0)
                p1, e1 = done[s] - 1, first[s]
                p2, e2 = (done[s + 1] - 1, first[s + 1]) if s + 1 < n_strips else (-1, 0)
                while close[ia] < 0:
                    b = -1
                    if p0 >= e0:
                        b = member[p0]
                    if p1 >= e1 and member[p1] > b:
                        b = member[p1]
                    if p2 >= e2 and member[p2] > b:
                        b = member[p2]
                    if b < 0:
                        break
                    if p0 >= e0 and member[p0] == b:
                        p0 -= 1
                    elif p1 >= e1 and member[p1] == b:
                        p1 -= 1
                    else:
                        p2 -= 1
                    if sa - sa_axis[b] > safety:
                        break
                    dx = sx[b] - xa
                    dy = sy[b] - ya
                    dz = sz[b] - za
                    if dx * dx + dy * dy + dz * dz < s2:
                        close[ia] = k
            done[s] += 1
    return best, bk, bi, bj


def by_strips(pos: np.ndarray, n_valid: int, safety: float, close: np.ndarray) -> bool:
    """Whether :func:`min_separation` checks ``pos`` by :func:`strip_sweep`: from ``STRIP_DRONES``
    drones, where the strips pay at sample 0 (a formation that later stops being one they pay for
    costs it more there than :func:`plain_sweep`); ``close`` scratch."""
    n = pos.shape[1]
    if n < STRIP_DRONES or n_valid < 2:
        return False
    best = plain_sweep(pos, 1, safety, close)[0]  # (sample 0's)
    return bool(n * max(best, safety) > STRIP_WINDOW * float(np.ptp(pos[0], axis=0).max()))


def min_separation(pos: np.ndarray, n_valid: int, safety: float, close: np.ndarray) -> tuple[float, int, int, int]:
    """The closest pair of ``pos`` (n_t, n, 3, C-contiguous) over samples 0..n_valid−1: (distance m,
    sample, i, j), and each drone's first sample within ``safety`` m of another into ``close``
    (n,): :func:`plain_sweep`'s, by :func:`strip_sweep` where :func:`by_strips`."""
    compile_measures()  # (on a first start, the helper's compile waited for, if it has them: ``leaves.compile_beside``)
    sweep = strip_sweep if by_strips(pos, n_valid, safety, close) else plain_sweep
    return sweep(pos, n_valid, safety, close)


SWEEP = types.Tuple((F, I, I, I))(F3, I, F, I1)
MEASURES = (PythonLeaf(plain_sweep, SWEEP), PythonLeaf(error_norms, types.void(F3, F3, F2)))
"""Both measures for the arrays a flight gives them (called from Python, compiled like the loops'
leaves, ``leaves.PythonLeaf``: on a first start possibly in the helper, ``leaves.compile_beside``)."""
BIG_MEASURE = PythonLeaf(strip_sweep, SWEEP)
"""The closest pair of a big flight (compiled when first needed, or by ``formation-designer compile``)."""


def compile_measures() -> None:
    """Compile (or load from the cache) both measures (a lock and a test once they are)."""
    for leaf in MEASURES:
        leaf.compile()
