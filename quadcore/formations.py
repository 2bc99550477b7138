"""Leader–follower formations (thesis §4, eqs. 47–48, Figs. 9, 14, 16, 17).

Drone 0 is the leader. Followers j = 1, 2, 3, … have rank ⌈j/2⌉ = (j+1)//2 and sides
+, −, +, −, … Every drone flies the leader's track with its own lateral offset δ (m), time
lag (s) and height offset (m); the controller is the same for all.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .errors import InputError
from .fields import CHOICE, NUMBER, ROWS, Spec, declare, dump, validate
from .tracks import OFFSET_MODES

MAX_DRONES = 10_000


@dataclass(frozen=True)
class Offsets:
    """Per-drone offsets, each (n_drones,): lateral δ (m), lag (s), height (m)."""

    lateral: np.ndarray
    lag: np.ndarray
    height: np.ndarray

    @property
    def n(self) -> int:
        return int(self.lateral.shape[0])


def ranks_and_sides(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Rank (j+1)//2 and side +1, −1, +1, … of drones 0..n−1; the leader has rank 0, side 0."""
    j = np.arange(n)
    rank = (j + 1) // 2
    side = np.where(j == 0, 0, np.where(j % 2 == 1, 1, -1))
    return rank, side


def _v(n: int, spacing: float, lag: float, height_step: float) -> Offsets:
    rank, side = ranks_and_sides(n)
    return Offsets(side * rank * spacing * 1.0, rank * lag * 1.0, np.zeros(n))


def _line(n: int, spacing: float, lag: float, height_step: float) -> Offsets:
    rank, side = ranks_and_sides(n)
    return Offsets(side * rank * spacing * 1.0, np.zeros(n), np.zeros(n))


def _heights(n: int, spacing: float, lag: float, height_step: float) -> Offsets:
    rank, side = ranks_and_sides(n)
    return Offsets(side * rank * spacing * 1.0, rank * lag * 1.0, rank * height_step * 1.0)


def _column(n: int, spacing: float, lag: float, height_step: float) -> Offsets:
    j = np.arange(n) * 1.0
    return Offsets(np.zeros(n), j * lag, np.zeros(n))


ShapeFn = Callable[[int, float, float, float], Offsets]

SHAPES: dict[str, tuple[ShapeFn, str]] = {
    "v": (_v, "V: radius χ + side·rank·Δχ, lag rank·Δt"),
    "line": (_line, "Line abreast: the V with Δt = 0 (Fig. 16)"),
    "heights": (_heights, "V on different heights: + rank·Δh (Fig. 17)"),
    "column": (_column, "Column: all on the leader's path, follower j lags j·Δt"),
    "custom": (_v, "Custom: one (Δχ, Δt, Δh) per drone in 'offsets'"),
}
"""The registry: formation shape → (offsets function, description)."""


OFFSET_ROW = (
    Spec(kind=NUMBER, doc="lateral offset", unit="m", min=-500.0, max=500.0, label="Δχ"),
    Spec(kind=NUMBER, doc="time lag", unit="s", min=0.0, max=600.0, label="Δt"),
    Spec(kind=NUMBER, doc="height offset", unit="m", min=-500.0, max=500.0, label="Δh"),
)


@dataclass(frozen=True)
class Formation:
    """A formation: shape, spacing Δχ (m), lag Δt (s), height step Δh (m), or custom offsets."""

    shape: str = declare("v", kind=CHOICE, choices=tuple(SHAPES), label="Shape",
                         doc="; ".join(f"{k}: {d}" for k, (_, d) in SHAPES.items()))  # fmt: skip
    spacing: float = declare(0.6, unit="m", doc="Δχ, lateral step per rank", min=-50.0, max=50.0,
                             label="Δχ spacing", ui=(-3.0, 3.0, 0.05))  # fmt: skip
    lag: float = declare(0.5, unit="s", doc="Δt, time lag per rank", min=0.0, max=60.0, label="Δt lag", ui=(0.0, 5.0, 0.05))
    height_step: float = declare(0.3, unit="m", doc="Δh, height step per rank (heights)", min=-50.0, max=50.0,
                                 label="Δh step", ui=(-2.0, 2.0, 0.05))  # fmt: skip
    offset_mode: str = declare("radius", kind=CHOICE, choices=tuple(OFFSET_MODES), label="Offset mode",
                               doc="; ".join(f"{k}: {v}" for k, v in OFFSET_MODES.items()))  # fmt: skip
    offsets: tuple[tuple[float, float, float], ...] | None = declare(
        None, kind=ROWS, rows=OFFSET_ROW, nullable=True, max_rows=MAX_DRONES, unit="[m, s, m]", label="Custom offsets",
        doc="custom shape: one [Δχ, Δt, Δh] per drone",
    )

    CROSS_RULES: ClassVar[tuple[str, ...]] = (
        "formation.offsets: the custom shape needs them, one row per drone (n_drones rows)",
        "formation.offset_mode 'normal' is not available on the lemniscate track",
    )

    def __post_init__(self) -> None:
        validate(self, "formation.")
        if self.shape == "custom" and self.offsets is None:
            raise InputError("formation.offsets", "the custom shape needs one [Δχ, Δt, Δh] per drone")

    def drone_offsets(self, n_drones: int) -> Offsets:
        """The offsets of drones 0..n_drones−1."""
        if not 1 <= n_drones <= MAX_DRONES:
            raise InputError("n_drones", f"must be in [1, {MAX_DRONES}], got {n_drones}")
        if self.shape == "custom":
            assert self.offsets is not None
            if len(self.offsets) != n_drones:
                raise InputError(
                    "formation.offsets", f"needs exactly n_drones = {n_drones} rows, got {len(self.offsets)}"
                )
            a = np.array(self.offsets, dtype=float).reshape(n_drones, 3)
            return Offsets(a[:, 0].copy(), a[:, 1].copy(), a[:, 2].copy())
        fn, _ = SHAPES[self.shape]
        return fn(n_drones, self.spacing, self.lag, self.height_step)

    def to_dict(self) -> dict[str, object]:
        out = dump(self)
        if out["offsets"] is None:
            del out["offsets"]
        if out["offset_mode"] == "radius":  # the default: files keep their form
            del out["offset_mode"]
        return out

    @classmethod
    def schema_extra(cls, s: dict[str, Any]) -> dict[str, Any]:
        """The custom shape needs its offsets."""
        s["if"] = {"properties": {"shape": {"const": "custom"}}, "required": ["shape"]}
        s["then"] = {"required": ["offsets"], "properties": {"offsets": {"type": "array"}}}
        return s
