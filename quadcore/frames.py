"""The one frame convention: world z up, Z-Y-X Euler angles, R = Rz(ψ) Ry(θ) Rx(φ) (eq. 3)."""

from __future__ import annotations

import numpy as np


def euler_to_wxyz(attitudes: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of R = Rz(ψ) Ry(θ) Rx(φ); ``attitudes`` (..., 3) as (φ, θ, ψ) rad."""
    a = np.asarray(attitudes, dtype=float) / 2.0
    cf, sf = np.cos(a[..., 0]), np.sin(a[..., 0])
    ct, st = np.cos(a[..., 1]), np.sin(a[..., 1])
    cp, sp = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [
            cf * ct * cp + sf * st * sp,
            sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp,
        ],
        axis=-1,
    )
