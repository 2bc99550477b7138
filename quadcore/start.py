"""Start states of a flight: on the reference, on a ground grid, or at given positions."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError

START_KINDS: dict[str, str] = {
    "reference": "at rest, level, at each drone's reference position at t = 0",
    "ground": "at rest, level, on a square grid on the ground (z = 0) centred on the origin",
    "positions": "at rest, level, at the given positions (one [x, y, z] in m per drone)",
}
"""The registry of start kinds → meaning."""


@dataclass(frozen=True)
class Start:
    """Where the drones start. ``spacing`` (m) is the ground grid's pitch."""

    kind: str = "reference"
    positions: tuple[tuple[float, float, float], ...] | None = None  # m, one per drone
    spacing: float = 1.0  # m, ground grid pitch

    def __post_init__(self) -> None:
        if self.kind not in START_KINDS:
            raise InputError("start.kind", f"unknown start {self.kind!r}; allowed: {sorted(START_KINDS)}")
        if isinstance(self.spacing, bool) or not isinstance(self.spacing, (int, float)) or not (
            math.isfinite(self.spacing) and 0.05 <= self.spacing <= 100
        ):
            raise InputError("start.spacing", f"must be in [0.05, 100] m, got {self.spacing!r}")
        if self.kind == "positions":
            if self.positions is None:
                raise InputError("start.positions", "the 'positions' start needs one [x, y, z] per drone")
            rows = []
            for i, row in enumerate(self.positions):
                if not isinstance(row, (list, tuple)) or len(row) != 3 or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and abs(v) <= 1e4
                    for v in row
                ):
                    raise InputError(f"start.positions[{i}]", f"must be [x, y, z], finite, |v| ≤ 1e4 m; got {row!r}")
                rows.append(tuple(float(v) for v in row))
            object.__setattr__(self, "positions", tuple(rows))

    def states(self, n_drones: int, reference_positions: np.ndarray) -> np.ndarray:
        """(n, 12) start states; ``reference_positions`` (n, 3) m at t = 0."""
        s0 = np.zeros((n_drones, 12))
        if self.kind == "reference":
            xyz = reference_positions
        elif self.kind == "ground":
            xyz = ground_grid(n_drones, self.spacing)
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
        out: dict[str, object] = {"kind": self.kind, "spacing": self.spacing}
        if self.positions is not None:
            out["positions"] = [list(p) for p in self.positions]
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
