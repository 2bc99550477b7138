"""What every compiled piece of the engine shares: numba's options, the types of its arguments
and sin/cos over lanes.

:func:`sincos` computes sin and cos as Cephes does (S. L. Moshier's ``sin.c``: the octant by
x·4/π, the argument reduced by π/4 in three parts, polynomials of degree 13 and 14 on
[−π/4, π/4]), written without a branch so that a loop over a block's lanes vectorises: a pair
costs 5 ns a drone against libm's 21 ns (``benchmarks/bench_engine.py`` shows what it saves on
a whole flight), within 2 units in the last place of libm's (tests/test_engine.py).
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

# the types of a compiled piece's arguments, for the signatures of leaves (``leaves.Leaf``)
I, F = nb.int64, nb.float64
F1, F2, F3, I1, B1 = nb.float64[::1], nb.float64[:, ::1], nb.float64[:, :, ::1], nb.int64[::1], nb.boolean[::1]

JIT: dict[str, Any] = dict(cache=True, nogil=True, fastmath=False, error_model="numpy", boundscheck=False)
# The engine's call graph is one level deep: each loop (an entry) calls "leaf" functions (``JIT``:
# the right-hand side, the references, a sample's record, ...), and everything those call is inlined
# into them (``INLINE``). numba finalises a function's machine code with all it calls linked in, so
# a deeper graph compiles each piece again at every level above it (a first flight took 36 s so).
INLINE: dict[str, Any] = dict(JIT, inline="always")
LEAF: dict[str, Any] = JIT

_FOPI = 1.27323954473516268615  # 4/π
_DP1, _DP2, _DP3 = 7.85398125648498535156e-1, 3.77489470793079817668e-8, 2.69515142907905952645e-15
_S = (1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6, -1.98412698295895385996e-4,
      8.33333333332211858878e-3, -1.66666666666666307295e-1)  # fmt: skip
_C = (-1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7, 2.48015872888517045348e-5,
      -1.38888888888730564116e-3, 4.16666666666665929218e-2)  # fmt: skip


@nb.njit(**INLINE)
def sincos(x):
    """(sin x, cos x) for |x| up to about 10⁸ (Cephes's reduction; see the module's text)."""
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
