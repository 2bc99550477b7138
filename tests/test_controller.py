"""Pole placement: closed-loop eigenvalues equal the requested poles; bad poles are refused."""

import control
import numpy as np
import pytest
import scipy.optimize

from quadcore import Scenario
from quadcore.controller import (
    CHAIN_SLICES,
    CHAINS,
    MIN_POLE,
    MIN_POLE_SCALE,
    ControllerConfig,
    Poles,
    chain_gains,
    chain_matrices,
    design,
)
from quadcore.errors import InputError

CASES = {
    "distinct": dict(x=(-1, -2, -3, -4), y=(-1.5, -2.5, -3.5, -4.5), z=(-2, -3), yaw=(-1, -5)),
    "repeated": dict(x=(-2, -2, -2, -2), y=(-3, -3, -1, -1), z=(-2, -2), yaw=(-4, -4)),
    "complex": dict(x=(-1 + 1j, -1 - 1j, -2 + 0.5j, -2 - 0.5j), y=(-3 + 2j, -3 - 2j, -1, -2), z=(-1 + 1j, -1 - 1j), yaw=(-2, -3)),
}


@pytest.mark.parametrize("case", CASES)
def test_closed_loop_polynomial_and_eigenvalues(case):
    poles = Poles(**CASES[case])
    d = design(poles)
    for name in CHAINS:
        block = d.A_cl[CHAIN_SLICES[name], CHAIN_SLICES[name]]
        want = np.array(CASES[case][name], dtype=complex)
        # characteristic polynomial: exact, even for repeated poles
        np.testing.assert_allclose(np.poly(block), np.real(np.poly(want)), rtol=1e-10, atol=1e-10)
        got = np.sort_complex(np.linalg.eigvals(block))
        tol = 1e-3 if case == "repeated" else 1e-8  # a k-fold eigenvalue moves by ~eps^(1/k)
        np.testing.assert_allclose(got, np.sort_complex(want), atol=tol)
    # the whole 12×12 loop, and K is block-diagonal
    np.testing.assert_allclose(np.poly(d.A_cl), np.real(np.poly(poles.all())), rtol=1e-9, atol=1e-9)
    assert np.count_nonzero(d.K) == 12


def test_gains_match_python_control_place_for_distinct_poles():
    for n, poles in ((4, [-1, -2, -3, -4]), (2, [-2, -5]), (4, [-1 + 1j, -1 - 1j, -3, -4])):
        A, B = chain_matrices(n)
        K = control.place(A, B, poles)
        np.testing.assert_allclose(chain_gains(poles), np.ravel(K), rtol=1e-9)


def test_in_cone_and_settling_time():
    d = design(Poles(**CASES["complex"]))
    assert not d.in_cone(30.0)  # −3 ± 2j has angle 33.7°
    assert d.in_cone(46.0)  # −1 ± 1j is at exactly 45°
    # z chain with a double pole −a: e₁(t) = (1 + a t) e^{−a t}; 2 % settling is a root
    a = 2.0
    d2 = design(Poles(z=(-a, -a)))
    exact = scipy.optimize.brentq(lambda t: (1 + a * t) * np.exp(-a * t) - 0.02, 0.5, 20)
    assert d2.settling_times()["z"] == pytest.approx(exact, abs=0.01)


@pytest.mark.parametrize(
    "poles, field, phrase",
    [
        (dict(x=(-1, -2, -3, 0.5)), "controller.poles.x[3]", "real part must be < 0"),
        (dict(z=(-1, 0)), "controller.poles.z[1]", "real part must be < 0"),
        (dict(y=(-1 + 1j, -2, -3, -4)), "controller.poles.y", "needs its conjugate"),
        (dict(x=(-1, -2, -3)), "controller.poles.x", "exactly 4"),
        (dict(yaw=(-1, -2, -3)), "controller.poles.yaw", "exactly 2"),
        (dict(yaw=(-1, -2, -3, -4)), "controller.poles.yaw", "exactly 2 poles (3 with controller.integral)"),
    ],
)
def test_bad_poles_are_refused_by_name(poles, field, phrase):
    with pytest.raises(InputError) as err:
        ControllerConfig(poles=Poles(**poles))
    assert err.value.field == field
    assert phrase in str(err.value)


def test_a_pole_slower_than_the_bound_is_refused_where_it_is_given_and_the_bound_scales_safely():
    """|re| ≥ MIN_POLE for a pole given in JSON (controller and observer): a subnormal real part times
    a pole_scale below 1 rounded to 0 and the design was refused naming a pole the request had
    given as stable. At the bound, the smallest pole_scale still leaves every pole stable."""
    for bad in (-5e-7, -5e-324, [-5e-324, 0.0]):
        with pytest.raises(InputError, match=r"real part must be ≤ -1e-06") as err:
            Scenario.from_dict({"controller": {"poles": {"x": [bad, -1, -2, -3]}, "pole_scale": 0.5}})
        assert err.value.field == "controller.poles.x[0]"
        with pytest.raises(InputError, match=r"real part must be ≤ -1e-06") as err:
            Scenario.from_dict({"sensing": {"estimator": {"kind": "observer", "poles": {"z": [bad, -7]}}}})
        assert err.value.field == "sensing.estimator.poles.z[0]"
    with pytest.raises(InputError, match="real part must be < 0"):  # (a pole at 0 is refused as unstable, as before)
        Scenario.from_dict({"controller": {"poles": {"z": [-0.0, -2]}}})
    c = Scenario.from_dict({"controller": {"poles": {"x": [-MIN_POLE, -1, -2, -3]}, "pole_scale": MIN_POLE_SCALE}}).controller
    slowest = min(abs(p.real) for p in c.poles.scaled(c.pole_scale).all())
    assert slowest == pytest.approx(MIN_POLE * MIN_POLE_SCALE, rel=1e-12) and np.all(np.linalg.eigvals(c.designed().A_cl).real < 0)


def test_poles_json_forms():
    p = Poles.from_dict({"x": [-1, [-2, 1], [-2, -1], -3], "z": [-2, -2]})
    assert p.x[1] == complex(-2, 1)
    assert Poles.from_dict(p.to_dict()) == p
    with pytest.raises(InputError, match=r"controller.poles.x\[0\]"):
        Poles.from_dict({"x": ["fast", -1, -2, -3]})
    with pytest.raises(InputError, match="finite"):
        Poles.from_dict({"z": [float("nan"), -1]})


@pytest.mark.parametrize("dt", [0.01, 0.04])
def test_transition_matrix_is_block_diagonal_and_a_semigroup(dt):
    """Φ(dt)² = Φ(2 dt), Φ(0) = I, and no coupling between chains."""
    ctl = design(Poles.from_dict({"x": [-3, -3, -3, -3], "y": [-2 + 1j, -2 - 1j, -3, -4], "z": [-5, -5]}))
    phi = ctl.transition_matrix(dt)
    np.testing.assert_allclose(phi @ phi, ctl.transition_matrix(2 * dt), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ctl.transition_matrix(0.0), np.eye(12), atol=0)
    off = np.ones((12, 12), bool)
    for sl in CHAIN_SLICES.values():
        off[sl, sl] = False
    assert not phi[off].any()


def test_core_linear_algebra_runs_blas_on_one_thread_and_restores_it():
    from threadpoolctl import threadpool_info

    from quadcore._blas import single_threaded_blas

    before = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
    with single_threaded_blas():
        assert all(i["num_threads"] == 1 for i in threadpool_info() if i["user_api"] == "blas")
    assert [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"] == before
