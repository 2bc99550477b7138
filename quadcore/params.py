"""Physical parameters of the quadcopter (thesis Table 1) and the rotor mixer.

Frame convention, written once for the whole package: the world frame has z up; the attitude
is given by Z-Y-X Euler angles (ψ yaw about z, then θ pitch about y, then φ roll about x), so
that a body vector maps to the world as ``R = Rz(ψ) @ Ry(θ) @ Rx(φ)`` (thesis eq. 3).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ._blas import single_threaded_blas
from .errors import InputError


@dataclass(frozen=True)
class QuadParams:
    """Quadcopter parameters; every field in SI units (thesis Table 1, k corrected).

    ``k = 2.98e-6`` (the table's 2.98e-9 is a typo: it would need 19,600 rad/s at hover).
    The rotor speed limit is ``omega_max``; left as ``None`` it follows from
    ``thrust_to_weight``, the ratio of full thrust ``4 k ω_max²`` to the weight ``m g``.
    """

    g: float = 9.81  # m/s², gravity
    m: float = 0.468  # kg, mass
    l: float = 0.225  # m, arm length: rotor centre to centre of mass  # noqa: E741
    k: float = 2.98e-6  # N·s², rotor thrust coefficient, f = k ω²
    b: float = 1.140e-7  # N·m·s², rotor drag (yaw torque) coefficient
    I_M: float = 3.357e-5  # kg·m², rotor moment of inertia
    Ixx: float = 4.856e-3  # kg·m²
    Iyy: float = 4.856e-3  # kg·m²
    Izz: float = 8.801e-3  # kg·m²
    thrust_to_weight: float = 2.5  # 1, full thrust / weight; sets omega_max when that is None
    omega_max: float | None = None  # rad/s, rotor speed limit; None → from thrust_to_weight

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise InputError(f"params.{f.name}", f"must be a finite number > 0, got {value!r}")
        if self.thrust_to_weight <= 1.0 and self.omega_max is None:
            raise InputError("params.thrust_to_weight", "must be > 1 (the drone must lift itself)")
        if self.omega_max is not None and self.omega_max <= self.omega_hover:
            raise InputError(
                "params.omega_max",
                f"must exceed the hover speed {self.omega_hover:.1f} rad/s, got {self.omega_max}",
            )

    @property
    def omega_hover(self) -> float:
        """Rotor speed at hover, rad/s: ``sqrt(m g / 4k)`` (≈ 620.6 rad/s for Table 1)."""
        return math.sqrt(self.m * self.g / (4.0 * self.k))

    @property
    def omega_limit(self) -> float:
        """The rotor speed limit in force, rad/s."""
        if self.omega_max is not None:
            return float(self.omega_max)
        return self.omega_hover * math.sqrt(self.thrust_to_weight)

    @property
    def inertia(self) -> np.ndarray:
        """Diagonal of the inertia tensor, kg·m², shape (3,)."""
        return np.array([self.Ixx, self.Iyy, self.Izz])

    def mixer(self) -> np.ndarray:
        """The 4×4 map from squared rotor speeds ω² (rad²/s²) to [T, τφ, τθ, τψ] (N, N·m).

        T = k Σ ωᵢ², τφ = l k (ω₄² − ω₂²), τθ = l k (ω₃² − ω₁²),
        τψ = b (ω₁² − ω₂² + ω₃² − ω₄²)  (thesis eqs. 8–10, T squared as corrected).
        """
        k, l, b = self.k, self.l, self.b
        return np.array(
            [
                [k, k, k, k],
                [0.0, -l * k, 0.0, l * k],
                [-l * k, 0.0, l * k, 0.0],
                [b, -b, b, -b],
            ]
        )

    def mixer_inverse(self) -> np.ndarray:
        """Inverse of :meth:`mixer`: [T, τφ, τθ, τψ] → ω², shape (4, 4)."""
        return _mixer_inverse(self).copy()

    def to_dict(self) -> dict[str, float | None]:
        return dataclasses.asdict(self)

    @classmethod
    def from_overrides(cls, overrides: Mapping[str, Any] | None) -> "QuadParams":
        """Table 1 with some fields replaced; unknown names are refused by name."""
        overrides = dict(overrides or {})
        known = {f.name for f in dataclasses.fields(cls)}
        for name in overrides:
            if name not in known:
                raise InputError(f"params.{name}", f"unknown parameter; allowed: {sorted(known)}")
        return cls(**overrides)


DEFAULT_PARAMS = QuadParams()

PARAM_UNITS: dict[str, str] = {
    "g": "m/s^2",
    "m": "kg",
    "l": "m",
    "k": "N s^2",
    "b": "N m s^2",
    "I_M": "kg m^2",
    "Ixx": "kg m^2",
    "Iyy": "kg m^2",
    "Izz": "kg m^2",
    "thrust_to_weight": "1",
    "omega_max": "rad/s",
}

__all__ = ["QuadParams", "DEFAULT_PARAMS", "PARAM_UNITS"]


@functools.lru_cache(maxsize=64)
def _mixer_inverse(params: QuadParams) -> np.ndarray:
    with single_threaded_blas():  # once per parameter set
        return np.linalg.inv(params.mixer())
