"""The flight engine: the compiled loops every flight runs in (numba). Private: the public API is
``simulate.fly`` (a prepared flight in, ``FlightResult`` out) and ``model``.

How it fits together (read in this order)::

    layout.py (quadcore)   named rows of the state, references, parameters and gains
    variant.py (quadcore)  the options, as run-time flags; which loop flies a flight
    lanes.py               numba's options and argument types, sin/cos over lanes
    leaves.py              leaves as first-class functions: compiled apart from the loops, two at a time
    reference.py           a block's references at a time: track terms, a plan's blends, the air
    law.py                 the control law: errors, feedback, hover or flat feedforward, rotor command
    physics.py             the right-hand side, one function a term: actuators, ground, rigid body, air
    wake.py                the wakes between drones (downwash): in a block, and over a whole flight
    nonlinear.py           the nonlinear loop: RK4 (RK3) steps, Hermite samples, refined and diverged lanes
    linear.py              the linear loop: the exact step of the error dynamics
    separation.py          tracking-error norms and the closest pair of a whole flight

Both loops hold a block of up to ``layout.LANES`` drones as structure of arrays (quantity r of
lane q at ``r * LANES + q``), so that each step's arithmetic runs over the block's drones in
SIMD lanes, and call the same control law.

The call graph is shallow: a loop (``nonlinear.fly``, ``linear.fly``) calls compiled leaves, and
what those call is inlined into them (``lanes.INLINE``), but for the control law, which two leaves
call (``law.control``: compiled once, linked into both). numba finalises a function with
everything it calls by name linked in, so each extra level compiles the pieces below it again (a
first flight took 36 s when the graph was three deep). So the large leaves (``physics.RATES``,
``reference.REFERENCES``, ``nonlinear.SAMPLE`` and ``MEASURE``, ``wake.LANE_WAKES``) are handed to
the loops as first-class functions (``leaves.Leaf``): each compiles once, apart from the loops,
and on a first start in a helper process beside them; only the small ones (the RK sums, a
divergence's test) are linked in. The flat feedforward (``law.FLAT_ERRORS``) is such a leaf too,
handed down to the control law; a flight without flat feedforward, an estimator or wakes in the
loop compiles only the stand-ins of their leaves (no body, never called). An option is a
flag tested once per block and step, outside the loops over lanes: a flight without it takes none
of its code.
"""

import hashlib
import os
from pathlib import Path


def _invalidate_stale_caches() -> None:
    """numba's cache checks each compiled function against its own source file only: a loop whose
    file is unchanged keeps the machine code of the pieces it links from other files, even after
    those changed (a ``git pull`` into an editable install does just that). So the engine's sources
    (its files, ``layout.py``, ``variant.py`` and ``downwash.py``, whose constants it compiles in) are hashed; where the
    hash differs from the one of the last import, every source's modification time is renewed, which
    invalidates every cached function of the engine. Read-only installs are left alone (an upgrade
    writes every file anew)."""
    here = Path(__file__).resolve().parent
    sources = sorted(here.glob("*.py")) + [here.parent / name for name in ("layout.py", "variant.py", "downwash.py")]
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()
    stamp = here / "__pycache__" / "engine-sources.sha256"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return
        stamp.parent.mkdir(exist_ok=True)
        for p in sources:
            os.utime(p)
        stamp.write_text(digest)
    except OSError:
        pass


_invalidate_stale_caches()
