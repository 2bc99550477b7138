"""Physical parameters of the quadcopter (thesis Table 1) and the rotor mixer.

Frame convention, written once for the whole package: the world frame has z up; the attitude
is given by Z-Y-X Euler angles (ψ yaw about z, then θ pitch about y, then φ roll about x), so
that a body vector maps to the world as ``R = Rz(ψ) @ Ry(θ) @ Rx(φ)`` (thesis eq. 3).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ._blas import single_threaded_blas
from .errors import InputError
from .fields import CUSTOM, Spec, build, declare, dump, validate, vector

DRAG_COEFFICIENT = Spec(kind="number", doc="translational drag coefficient", unit="kg/s", min=0.0, max=100.0)
MIN_ROTOR_TIME_CONSTANT = 0.002  # s: the nonlinear integrator then steps 0.2 ms (h ≤ 0.1 τ)
LUUKKONEN_DRAG = 0.25
"""kg/s per axis: the drag of the quadcopter model the thesis builds on (Luukkonen 2011, A_x = A_y = A_z = 0.25)."""


@dataclass(frozen=True)
class QuadParams:
    """Quadcopter parameters; every field in SI units (thesis Table 1, k corrected). The ranges
    span toy to heavy-lift quadcopters with margin and keep the linear algebra well defined.

    ``k = 2.98e-6`` (the table's 2.98e-9 is a typo: it would need 19,600 rad/s at hover).
    The rotor speed limit is ``omega_max``; left as ``None`` it follows from
    ``thrust_to_weight``, the ratio of full thrust ``4 k ω_max²`` to the weight ``m g``.
    """

    g: float = declare(9.81, unit="m/s^2", doc="gravity", min=0.1, max=100.0)
    m: float = declare(0.468, unit="kg", doc="mass", min=1e-3, max=1000.0)
    l: float = declare(0.225, unit="m", doc="arm length: rotor centre to centre of mass", min=1e-3, max=10.0)  # noqa: E741
    k: float = declare(2.98e-6, unit="N s^2", doc="rotor thrust coefficient, f = k ω²", min=1e-12, max=1.0)
    b: float = declare(1.140e-7, unit="N m s^2", doc="rotor drag (yaw torque) coefficient", min=1e-15, max=1.0)
    I_M: float = declare(3.357e-5, unit="kg m^2", doc="rotor moment of inertia", min=1e-12, max=10.0)
    Ixx: float = declare(4.856e-3, unit="kg m^2", doc="moment of inertia about body x", min=1e-9, max=100.0)
    Iyy: float = declare(4.856e-3, unit="kg m^2", doc="moment of inertia about body y", min=1e-9, max=100.0)
    Izz: float = declare(8.801e-3, unit="kg m^2", doc="moment of inertia about body z", min=1e-9, max=100.0)
    thrust_to_weight: float = declare(2.5, unit="1", doc="full thrust 4 k ω_max² over the weight m g; sets omega_max when that is null",
                                      min=1.0, max=100.0, min_exclusive=True)  # fmt: skip
    omega_max: float | None = declare(None, unit="rad/s", doc="rotor speed limit; null: from thrust_to_weight (must exceed the hover speed)",
                                      min=0.0, max=1e6, min_exclusive=True, nullable=True)  # fmt: skip

    rotor_time_constant: float | None = declare(None, unit="s", nullable=True, min=MIN_ROTOR_TIME_CONSTANT, max=1.0, label="Rotor lag τ",
                                                ui=(0.005, 0.2, 0.005),
                                                doc="first-order rotor lag: each rotor's speed follows its command as "
                                                    "ω̇ = (ω_cmd − ω)/τ (RotorPy's motor model; the command saturates); "
                                                    "null: the rotors turn at their commands at once (the thesis's)")  # fmt: skip
    rotor_radius: float = declare(0.1, unit="m", doc="propeller radius R: the rotors' disk area (downwash) and ground effect",
                                  min=0.01, max=5.0, label="Rotor radius", ui=(0.02, 0.5, 0.01))  # fmt: skip
    drag: tuple[float, float, float] = declare((0.0, 0.0, 0.0), kind=CUSTOM, unit="kg/s", custom=vector(DRAG_COEFFICIENT),
                                               doc="translational drag F = −D (v − w), D = diag(A_x, A_y, A_z) in the world frame, "
                                                   "v the velocity, w the wind; [0, 0, 0]: the thesis's model (no air); "
                                                   "Luukkonen 2011 gives 0.25 kg/s")  # fmt: skip

    CROSS_RULES: ClassVar[tuple[str, ...]] = ("params.omega_max, when given, exceeds the hover speed sqrt(m g / 4 k)",)

    def __post_init__(self) -> None:
        validate(self, "params.")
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
    def drag_rates(self) -> np.ndarray:
        """D / m per axis (1/s): the acceleration −(D/m)(v − w) that drag gives, shape (3,)."""
        return np.asarray(self.drag, dtype=float) / self.m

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
        return dump(self)

    def overrides(self) -> dict[str, float | None]:
        """Only the parameters that differ from Table 1 (the JSON form of ``params`` and
        ``controller.design_params``)."""
        table = QuadParams().to_dict()
        return {k: v for k, v in self.to_dict().items() if v != table[k]}

    @classmethod
    def from_overrides(cls, overrides: Mapping[str, Any] | None) -> QuadParams:
        """Table 1 with some fields replaced; unknown names are refused by name."""
        return build(cls, {} if overrides is None else overrides, "params")


__all__ = ["QuadParams"]


@functools.lru_cache(maxsize=64)
def _mixer_inverse(params: QuadParams) -> np.ndarray:
    with single_threaded_blas():  # once per parameter set
        return np.linalg.inv(params.mixer())
