"""Leader–follower formations (thesis §4, eqs. 47–48, Figs. 9, 14, 16, 17).

Drone 0 is the leader. Followers j = 1, 2, 3, … have rank ⌈j/2⌉ = (j+1)//2 and sides
+, −, +, −, … Every drone flies the leader's track with its own lateral offset δ (m), time
lag (s) and height offset (m); the controller is the same for all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .errors import InputError

MAX_DRONES = 5000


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


@dataclass(frozen=True)
class Formation:
    """A formation: shape, spacing Δχ (m), lag Δt (s), height step Δh (m), or custom offsets."""

    shape: str = "v"
    spacing: float = 0.6  # m, Δχ
    lag: float = 0.5  # s, Δt
    height_step: float = 0.3  # m, Δh
    offsets: tuple[tuple[float, float, float], ...] | None = None  # custom: (Δχ m, Δt s, Δh m) per drone

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise InputError("formation.shape", f"unknown shape {self.shape!r}; allowed: {sorted(SHAPES)}")
        for name, lo, hi, unit in (("spacing", -50.0, 50.0, "m"), ("lag", 0.0, 60.0, "s"), ("height_step", -50.0, 50.0, "m")):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"formation.{name}", f"must be a finite number, got {v!r}")
            if not lo <= v <= hi:
                raise InputError(f"formation.{name}", f"must be in [{lo}, {hi}] {unit}, got {v}")
        if self.shape == "custom":
            if self.offsets is None:
                raise InputError("formation.offsets", "the custom shape needs one [Δχ, Δt, Δh] per drone")
            rows = []
            for i, row in enumerate(self.offsets):
                where = f"formation.offsets[{i}]"
                if not isinstance(row, (list, tuple)) or len(row) != 3:
                    raise InputError(where, "must be [Δχ (m), Δt (s), Δh (m)]")
                vals = []
                for v in row:
                    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                        raise InputError(where, f"must hold finite numbers, got {row!r}")
                    vals.append(float(v))
                if not (abs(vals[0]) <= 500 and 0.0 <= vals[1] <= 600 and abs(vals[2]) <= 500):
                    raise InputError(where, "allowed: |Δχ| ≤ 500 m, 0 ≤ Δt ≤ 600 s, |Δh| ≤ 500 m")
                rows.append(tuple(vals))
            object.__setattr__(self, "offsets", tuple(rows))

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
        out: dict[str, object] = {
            "shape": self.shape,
            "spacing": self.spacing,
            "lag": self.lag,
            "height_step": self.height_step,
        }
        if self.offsets is not None:
            out["offsets"] = [list(r) for r in self.offsets]
        return out


def custom_offsets(rows: Sequence[Sequence[float]]) -> tuple[tuple[float, float, float], ...]:
    """Helper for scripts: a list of [Δχ, Δt, Δh] rows as the formation's ``offsets``."""
    return tuple((float(a), float(b), float(c)) for a, b, c in rows)
