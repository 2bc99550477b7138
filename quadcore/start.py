"""Start states of a flight: on the reference, on a ground grid, or at given positions."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .errors import InputError
from .fields import CHOICE, NUMBER, ROWS, Spec, declare, dump, validate
from .formations import MAX_DRONES

START_KINDS: dict[str, str] = {
    "reference": "at rest, level, at each drone's reference position at t = 0",
    "ground": "at rest, level, on a square grid on the ground (z = 0) centred on the origin",
    "below": "at rest, level, on the ground (z = 0) directly below each drone's reference position at t = 0",
    "positions": "at rest, level, at the given positions (one [x, y, z] in m per drone)",
}
"""The registry of start kinds → meaning."""


POSITION_ROW = tuple(Spec(kind=NUMBER, doc=f"{c} position", unit="m", min=-1e4, max=1e4, label=c) for c in "xyz")


@dataclass(frozen=True)
class Start:
    """Where the drones start: on their references, on a ground grid, or at given positions."""

    kind: str = declare("reference", kind=CHOICE, choices=tuple(START_KINDS), label="Start",
                        doc="; ".join(f"{k}: {v}" for k, v in START_KINDS.items()))  # fmt: skip
    positions: tuple[tuple[float, float, float], ...] | None = declare(
        None, kind=ROWS, rows=POSITION_ROW, nullable=True, max_rows=MAX_DRONES, unit="m",
        doc="the 'positions' start: one [x, y, z] per drone",
    )  # fmt: skip
    spacing: float = declare(1.0, unit="m", doc="pitch of the ground grid", min=0.05, max=100.0, label="Ground grid pitch")

    CROSS_RULES: ClassVar[tuple[str, ...]] = ("start.positions: the 'positions' start needs them, one row per drone",)

    def __post_init__(self) -> None:
        validate(self, "start.")
        if self.kind == "positions" and self.positions is None:
            raise InputError("start.positions", "the 'positions' start needs one [x, y, z] per drone")

    @classmethod
    def schema_extra(cls, s: dict[str, Any]) -> dict[str, Any]:
        """The 'positions' start needs its positions."""
        s["if"] = {"properties": {"kind": {"const": "positions"}}, "required": ["kind"]}
        s["then"] = {"required": ["positions"], "properties": {"positions": {"type": "array"}}}
        return s

    def states(self, n_drones: int, reference_positions: np.ndarray) -> np.ndarray:
        """(n, 12) start states; ``reference_positions`` (n, 3) m at t = 0."""
        s0 = np.zeros((n_drones, 12))
        if self.kind == "reference":
            xyz = reference_positions
        elif self.kind == "ground":
            xyz = ground_grid(n_drones, self.spacing)
        elif self.kind == "below":
            xyz = np.array(reference_positions, dtype=float).reshape(n_drones, 3).copy()
            xyz[:, 2] = 0.0
        else:
            assert self.positions is not None
            if len(self.positions) != n_drones:
                raise InputError(
                    "start.positions", f"needs exactly n_drones = {n_drones} rows, got {len(self.positions)}"
                )
            xyz = np.array(self.positions, dtype=float).reshape(n_drones, 3)
        s0[:, [0, 2, 4]] = xyz
        return s0

    def to_dict(self) -> dict[str, object]:
        out = dump(self)
        if out["positions"] is None:
            del out["positions"]
        return out


def ground_grid(n_drones: int, spacing: float) -> np.ndarray:
    """(n, 3) positions on a square grid of pitch ``spacing`` m at z = 0, centred on the origin."""
    cols = math.ceil(math.sqrt(n_drones))
    j = np.arange(n_drones)
    ix, iy = j % cols, j // cols
    rows = math.ceil(n_drones / cols)
    x = (ix - (cols - 1) / 2) * spacing
    y = (iy - (rows - 1) / 2) * spacing
    return np.column_stack([x, y, np.zeros(n_drones)])
