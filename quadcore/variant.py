"""What changes a flight's code path, named once: the options of ``OPTIONS`` and the ``Variant``
of a prepared flight.

The engine compiles one loop per model (``LOOPS``); every option is a run-time switch inside it,
a bit of ``Variant.flags`` tested once per block and step, outside the loops over drones. A
flight's variant is derived once from its prepared flight (``flight.PreparedFlight.variant``);
the loop it flies, what ``formation-designer compile`` and ``serve``'s warm-up compile, and the
designer's "the first flight with …" message are all read from here.

A new option (a force, an actuator model, a controller) is one ``OPTIONS`` entry: its flag, its
words, and when a prepared flight has it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .layout import ESTIMATE, INTEGRALS, N_BODY, ROTORS

# the flags (bits of Variant.flags) the compiled code tests
FLAT, INTEGRAL, ESTIMATOR, PLAN, WIND, DRAG, RK3, ROTOR_LAG, GROUND_EFFECT, DOWNWASH = (1 << i for i in range(10))

LOOPS = ("linear", "nonlinear")
"""The compiled flight loops, one per model (``engine.linear``, ``engine.nonlinear``)."""


@dataclass(frozen=True)
class Option:
    """One run-time switch of the engine: its ``flag``, how the designer names it, the models whose
    flights it changes, and ``when`` a prepared flight has it."""

    flag: int
    words: str
    when: Callable[[Any], bool]
    models: tuple[str, ...] = LOOPS


def _nonlinear(f: Any) -> bool:
    return f.model.value == "nonlinear"


OPTIONS: dict[str, Option] = {
    "plan": Option(PLAN, "take-off, formation changes or landing", lambda f: f.schedule.shape[0] > 0),
    "integral": Option(INTEGRAL, "integral action", lambda f: f.design.integral),
    "flat": Option(FLAT, "flat feedforward", lambda f: f.feedforward == "flat" and _nonlinear(f), ("nonlinear",)),
    "estimator": Option(ESTIMATOR, "a state estimator", lambda f: f.estimator is not None),
    "wind": Option(WIND, "wind", lambda f: f.airflow is not None),
    "drag": Option(DRAG, "drag", lambda f: any(f.params.drag)),
    "rotor_lag": Option(ROTOR_LAG, "rotor lag", lambda f: f.params.rotor_time_constant is not None and _nonlinear(f), ("nonlinear",)),
    "ground_effect": Option(GROUND_EFFECT, "ground effect", lambda f: f.ground_effect and _nonlinear(f), ("nonlinear",)),
    "downwash": Option(DOWNWASH, "downwash", lambda f: f.downwash and _nonlinear(f), ("nonlinear",)),
}
"""The registry of the engine's options: name → :class:`Option`."""


@dataclass(frozen=True)
class Variant:
    """The code path of a flight: its model's loop, the options it has on, and whether the
    nonlinear integrator takes third-order steps (``simulate.RK3_STEP_TIMES_POLE``)."""

    model: str
    options: frozenset[str] = frozenset()
    rk3: bool = False

    @classmethod
    def of(cls, flight: Any, *, rk3: bool = False) -> Variant:
        """The variant of a prepared flight (``flight.PreparedFlight``)."""
        return cls(flight.model.value, frozenset(name for name, o in OPTIONS.items() if o.when(flight)), rk3)

    @property
    def loop(self) -> str:
        """The compiled loop that flies it (one of ``LOOPS``)."""
        return self.model

    @property
    def flags(self) -> int:
        return sum(OPTIONS[name].flag for name in self.options) | (RK3 if self.rk3 else 0)

    @property
    def segments(self) -> tuple[tuple[int, int], ...]:
        """The state rows the nonlinear loop integrates (``layout``), as (start, stop) ranges: the
        body's and those of the parts the options add (integrals, rotor speeds, an estimate)."""
        parts = [(0, N_BODY)]
        for name, (start, size) in (("integral", (INTEGRALS, 4)), ("rotor_lag", (ROTORS, 4)), ("estimator", (ESTIMATE, N_BODY))):
            if name in self.options:
                if parts[-1][1] == start:
                    parts[-1] = (parts[-1][0], start + size)
                else:
                    parts.append((start, start + size))
        return tuple(parts)

    def words(self) -> str:
        """The options in words (for the designer: "integral action and rotor lag"); '' for none."""
        names = [OPTIONS[name].words for name in OPTIONS if name in self.options]
        return ", ".join(names[:-1]) + (" and " if len(names) > 1 else "") + (names[-1] if names else "")
