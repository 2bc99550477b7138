"""Compile every loop the product can fly, once per machine (into numba's cache, or
``NUMBA_CACHE_DIR``): what ``formation-designer compile`` runs and ``serve``'s warm-up compiles.

One compiled loop per model (``variant.LOOPS``: every option is a run-time switch inside it),
the flight's measures, and downwash's wakes between the steps of large coupled runs; each is
compiled by flying or measuring a tiny flight through the same code a user's flight takes, so
that nothing a user flies compiles again.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import numpy as np

from .variant import LOOPS


def _fly(model: str) -> Callable[[], None]:
    def go() -> None:
        from .controller import ControllerConfig
        from .flight import prepare
        from .scenario import Scenario
        from .simulate import Model, fly

        if model == "nonlinear":  # the leaves of every option (a flight compiles its own options' alone)
            from .engine import nonlinear

            nonlinear.leaves(flat=True, estimator=True, coupled=True)
        # flat feedforward's errors (``law.FLAT_ERRORS``) and their stand-in: both flown, the flat
        # one first (the designer's first design flies it)
        for feedforward in ("flat", "hover") if model == "nonlinear" else ("hover",):
            fly(prepare(Scenario(n_drones=2, duration=0.1, model=Model(model), controller=ControllerConfig(feedforward=feedforward))))

    return go


def _measures() -> None:
    from .engine import separation

    separation.compile_measures()


def _wakes() -> None:
    """The wakes between the steps of a run too large for the loop (as the nonlinear loop calls
    them: a leaf), and the linear model's."""
    from .engine import wake

    wake.wake_field(np.zeros((2, 2, 3)), 1.0, 0.1, 1.225, 2, np.zeros((2, 2, 3)), wake.RECEIVE)


def _big_measures() -> None:
    from .engine import separation

    separation.BIG_MEASURE.compile()


ITEMS: tuple[tuple[str, Callable[[], None]], ...] = (
    ("nonlinear loop", _fly("nonlinear")),  # the designer's first picture: the nonlinear loop and the measures
    ("flight measures", _measures),  # every flight's
    *((f"{model} loop", _fly(model)) for model in LOOPS if model != "nonlinear"),
    ("wakes", _wakes),  # downwash's: a run too large for a block, the linear model's
    ("big flights' closest pair", _big_measures),  # from separation.STRIP_DRONES drones
)
"""What is compiled, in order: (name, what compiles it)."""


def compile_all(names: tuple[str, ...] | None = None) -> Iterator[tuple[str, float]]:
    """Compile (or load from the cache) each of ``ITEMS`` (those named in ``names``, if given); yields
    (name, seconds) as each is done."""
    for name, go in ITEMS:
        if names is None or name in names:
            t0 = time.perf_counter()
            go()
            yield name, time.perf_counter() - t0
