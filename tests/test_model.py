"""Physics of the model: hover equilibrium, Jacobian = (A, B), ranks, independent checks."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadcore.model import (
    hover_linearization,
    input_derivative,
    numerical_jacobian,
    rotor_speeds_squared,
    state_derivative,
)
from quadcore.params import QuadParams

P = QuadParams()


def test_hover_speed_from_corrected_k():
    assert P.omega_hover == pytest.approx(620.6, abs=0.1)
    # thrust-to-weight 2.5 → ω_max = ω_hover·√2.5
    assert P.omega_limit == pytest.approx(620.6 * np.sqrt(2.5), rel=1e-3)


@pytest.mark.parametrize("where", [np.zeros(12), np.array([3.0, 0, -2.0, 0, 5.0, 0, 0, 0, 0, 0, 1.2, 0])])
def test_hover_is_an_equilibrium(where):
    w2 = np.full(4, P.omega_hover**2)
    np.testing.assert_allclose(state_derivative(where, w2, P), np.zeros(12), atol=1e-12)


def test_mixer_round_trip_and_hover_input():
    u = np.array([0.3, 1e-3, -2e-3, 5e-4])
    w2 = rotor_speeds_squared(u, P)
    wrench = P.mixer() @ w2
    np.testing.assert_allclose(wrench, [u[0] + P.m * P.g, *u[1:]], rtol=1e-12)
    np.testing.assert_allclose(rotor_speeds_squared(np.zeros(4), P), np.full(4, P.omega_hover**2), rtol=1e-12)


def test_jacobian_at_hover_equals_analytic_A_B():
    lin = hover_linearization(P)
    A, B = numerical_jacobian(P)
    np.testing.assert_allclose(A, lin.A, atol=1e-6)
    np.testing.assert_allclose(B, lin.B, rtol=1e-6, atol=1e-6 * np.abs(lin.B).max())
    # the thesis's entries (eqs. 25–28)
    assert lin.A[1, 8] == P.g and lin.A[3, 6] == -P.g
    assert lin.B[5, 0] == pytest.approx(1 / P.m) and lin.B[9, 2] == pytest.approx(1 / P.Iyy)


def test_controllable_and_observable():
    lin = hover_linearization(P)
    assert lin.controllability_rank == 12
    assert lin.observability_rank == 12


def test_translation_matches_independent_rotation():
    """m ξ̈ = −m g e_z + R(φ, θ, ψ) [0, 0, T], R = Rz Ry Rx (eq. 3, 11), via scipy's Rotation."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        s = rng.normal(size=12) * 0.4
        w2 = P.omega_hover**2 * (1 + 0.3 * rng.random(4))
        ds = state_derivative(s, w2, P)
        T = P.k * w2.sum()
        R = Rotation.from_euler("ZYX", [s[10], s[8], s[6]]).as_matrix()
        acc = R @ np.array([0, 0, T]) / P.m - np.array([0, 0, P.g])
        np.testing.assert_allclose(ds[[1, 3, 5]], acc, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(ds[[0, 2, 4, 6, 8, 10]], s[[1, 3, 5, 7, 9, 11]])


def _W(eta):
    phi, th, _ = eta
    return np.array(
        [
            [1, 0, -np.sin(th)],
            [0, np.cos(phi), np.cos(th) * np.sin(phi)],
            [0, -np.sin(phi), np.cos(phi) * np.cos(th)],
        ]
    )


def test_rotation_obeys_eulers_equation_in_body_rates():
    """ν = W(η) η̇ and I ν̇ = −ν × Iν − I_M ω_Γ (ν × e_z) + τ (eqs. 5, 12–13), checked by
    differentiating ν along the model's own η̈ (central differences)."""
    rng = np.random.default_rng(2)
    I = P.inertia
    for _ in range(10):
        s = rng.normal(size=12) * 0.5
        w2 = P.omega_hover**2 * (1 + 0.4 * rng.random(4))
        ds = state_derivative(s, w2, P)
        eta, deta, ddeta = s[[6, 8, 10]], s[[7, 9, 11]], ds[[7, 9, 11]]
        h = 1e-6
        def nu(d, eta=eta, deta=deta, ddeta=ddeta):
            return _W(eta + d * deta) @ (deta + d * ddeta)

        dnu = (nu(h) - nu(-h)) / (2 * h)
        w = np.sqrt(w2)
        om_g = w[0] - w[1] + w[2] - w[3]
        tau = (P.mixer() @ w2)[1:]
        v = nu(0.0)
        rhs = -np.cross(v, I * v) - P.I_M * om_g * np.cross(v, [0, 0, 1]) + tau
        np.testing.assert_allclose(I * dnu, rhs, rtol=1e-5, atol=1e-9)


def test_linear_model_error_is_second_order():
    """Near hover, nonlinear − linear shrinks with the square of the distance from hover."""
    lin = hover_linearization(P)
    rng = np.random.default_rng(3)
    s = rng.normal(size=12)
    u = rng.normal(size=4) * np.array([1.0, 1e-2, 1e-2, 1e-2])

    def gap(eps):
        return np.abs(input_derivative(eps * s, eps * u, P) - lin.A @ (eps * s) - lin.B @ (eps * u)).max()

    ratio = gap(1e-2) / gap(1e-3)
    assert 70 < ratio < 130  # ≈ 100 for a quadratic remainder


def test_quaternions_follow_the_zyx_convention():
    from quadcore.frames import euler_to_wxyz

    rng = np.random.default_rng(4)
    att = rng.uniform(-1.2, 1.2, size=(50, 3))
    q = euler_to_wxyz(att)
    ref = Rotation.from_euler("ZYX", att[:, ::-1]).as_quat()  # scipy: (x, y, z, w)
    ref = np.column_stack([ref[:, 3], ref[:, :3]])
    sign = np.sign(np.sum(q * ref, axis=1))[:, None]
    np.testing.assert_allclose(q, ref * sign, atol=1e-12)
