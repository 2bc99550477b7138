"""Drag, wind and Dryden turbulence: closed forms, an independent solver and statistics.

Statistical checks state their tolerance: a Welch estimate averaged over K segments has a
relative standard error of about 1/√K per bin; a band of b bins about 1/√(K·b) (the bins are
nearly independent), so a band holding thousands of segment-bins is within a few per cent.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from quadcore import wind
from quadcore.controller import ControllerConfig
from quadcore.errors import InputError
from quadcore.flight import run
from quadcore.params import QuadParams
from quadcore.scenario import Scenario
from quadcore.simulate import PreparedFlight, simulate
from quadcore.tracks import TrackTerms

HOLD_HEIGHT = 3.0


def _hold(params: QuadParams, wind_samples: np.ndarray, duration: float, model: str, integral: bool = False, rate: float = 100.0):
    """One drone holding (0, 0, 3 m) from rest there, in the given wind."""
    design = ControllerConfig(integral=integral).designed()
    terms = TrackTerms.zeros(1, [0.3])
    terms.poly[0, 2, 0] = HOLD_HEIGHT
    s0 = np.zeros((1, 12))
    s0[0, 4] = HOLD_HEIGHT
    return simulate(PreparedFlight(model=model, params=params, design=design, terms=terms, lag=np.zeros(1), start_states=s0,
                                   duration=duration, sample_rate=rate), wind=wind_samples)  # fmt: skip


def _steady(w: np.ndarray, T: float, rate: float = 100.0) -> np.ndarray:
    return np.broadcast_to(w, (int(round(T * rate)) + 1, 1, 3)).copy()


def test_constant_wind_gives_the_static_gain_offset_of_each_chain():
    """Hovering in a constant wind w with drag D: the linear loop settles where each chain's
    error dynamics are at rest. x chain: ė₂ = e₃ − (D/m)(e₂ − v_r + w) = 0 and ė₄ = −Σ kᵢ eᵢ = 0
    with e₂ = e₄ = 0 give e₃ = (D/m) w and k₁ e₁ + k₃ e₃ = 0, so x − x_r = −e₁ = k₃ D w / (m k₁);
    y alike (k₇, k₅); z: ė₁₀ = ε₃ − (D/m) w = 0 gives z − z_r = D w / (m k₉)."""
    p = QuadParams(drag=(0.25, 0.3, 0.2))
    w = np.array([3.0, -2.0, 1.0])
    k = ControllerConfig().designed().gain_vector
    predicted = np.array([k[2] * p.drag[0] * w[0] / (p.m * k[0]), k[6] * p.drag[1] * w[1] / (p.m * k[4]), p.drag[2] * w[2] / (p.m * k[8])])
    r = _hold(p, _steady(w, 60.0), 60.0, "linear")
    offset = r.positions[-1, 0] - [0.0, 0.0, HOLD_HEIGHT]
    np.testing.assert_allclose(offset, predicted, rtol=1e-3)
    # the nonlinear model: horizontally within a few per cent of the linear prediction; its
    # thrust is tilted against the horizontal drag, so it loses height where the linear one rises
    nl = _hold(p, _steady(w, 60.0), 60.0, "nonlinear")
    off_nl = nl.positions[-1, 0] - [0.0, 0.0, HOLD_HEIGHT]
    np.testing.assert_allclose(off_nl[:2], predicted[:2], rtol=0.05)
    tilt = float(np.arccos(np.cos(nl.attitudes[-1, 0, 0]) * np.cos(nl.attitudes[-1, 0, 1])))
    lost = p.g * (1.0 - math.cos(tilt)) / k[8]  # the thrust's vertical deficit through the z chain's gain
    assert off_nl[2] == pytest.approx(predicted[2] - lost, rel=0.1)


def test_integral_action_removes_the_steady_wind_offset():
    p = QuadParams(drag=(0.25, 0.25, 0.25))
    r = _hold(p, _steady(np.array([2.0, 1.0, 0.5]), 120.0), 120.0, "linear", integral=True)
    assert np.max(np.abs(r.positions[-1, 0] - [0.0, 0.0, HOLD_HEIGHT])) < 1e-3


def test_linear_disturbance_step_is_the_exact_discretisation_of_a_held_input():
    """The linear loop's e_{k+1} = Φ e_k + Γ d_k against scipy's lsim of the continuous error
    system ė = (A_cl − D/m at the velocity errors) e + G d with d held over each step (ZOH)."""
    p = QuadParams(drag=(0.4, 0.1, 0.3))
    rate, T = 50.0, 8.0
    n = int(T * rate) + 1
    rng = np.random.default_rng(3)
    w = np.cumsum(rng.normal(0.0, 0.3, (n, 1, 3)), axis=0)  # a wandering wind, held per step
    r = _hold(p, w, T, "linear", rate=rate)
    design = ControllerConfig().designed()
    A = design.A_cl.copy()
    G = np.zeros((12, 3))
    rates = p.drag_rates
    for c, v in enumerate((1, 5, 9)):
        A[v, v] -= rates[c]
        G[v, c] = 1.0
    d = rates * (0.0 - w[:, 0, :])  # v_r = 0 while holding
    t = np.arange(n) / rate
    _, _, e = scipy.signal.lsim((A, G, np.eye(12), np.zeros((12, 3))), d, t, X0=np.zeros(12), interp=False)
    np.testing.assert_allclose(r.positions[:, 0, 0], -e[:, 0], atol=1e-9)
    np.testing.assert_allclose(r.positions[:, 0, 1], -e[:, 4], atol=1e-9)
    np.testing.assert_allclose(r.positions[:, 0, 2], HOLD_HEIGHT - e[:, 8], atol=1e-9)


@pytest.mark.parametrize("component", ["u", "v"])
def test_dryden_component_has_the_dryden_variance_and_spectrum(component):
    sigma, L, V, fs = 1.5, 10.0, 5.0, 20.0
    x = wind.component_series(component, sigma, L, V / fs, 400_000, np.random.default_rng(11))
    # variance: the record spans 100,000 m = 10,000 L, so about 5,000 independent stretches: ±3 % is 2σ
    assert x.var() == pytest.approx(sigma**2, rel=0.03)
    f, S = scipy.signal.welch(x, fs=fs, nperseg=4096)  # 195 segments (with overlap about 390)
    analytic = 2.0 * math.pi * wind.dryden_psd(component, 2.0 * math.pi * f, sigma, L, V)  # per Hz
    for lo, hi in ((0.03, 0.1), (0.1, 0.3), (0.3, 1.0), (1.0, 2.0)):  # below fs/10: no aliasing to speak of
        band = (f >= lo) & (f < hi)
        # ≥ 14 bins × 195 segments: relative standard error ≤ 2 %; 6 % is 3σ
        assert S[band].mean() / analytic[band].mean() == pytest.approx(1.0, abs=0.06), (lo, hi)
    # the covariance along the wind: e^{−ξ/L} (u), e^{−ξ/L}(1 − ξ/2L) (v, w)
    for lag in (1, 20, 80):
        xi = lag * V / fs
        expected = math.exp(-xi / L) * (1.0 if component == "u" else 1.0 - xi / (2 * L))
        assert np.mean(x[:-lag] * x[lag:]) / sigma**2 == pytest.approx(expected, abs=0.04)


def test_low_altitude_scales_follow_mil_f_8785c():
    turb = wind.Turbulence()
    sigma, length = turb.scales(wind_speed=6.0, height=30 * wind.FT)  # 30 ft
    base = 0.177 + 0.000823 * 30
    assert sigma[2] == pytest.approx(0.6)
    assert sigma[0] == sigma[1] == pytest.approx(0.6 / base**0.4)
    assert length[2] == pytest.approx(30 * wind.FT)
    assert length[0] == length[1] == pytest.approx(30 / base**1.2 * wind.FT)
    sigma, length = wind.Turbulence(intensity=0.7, length_scale=40.0).scales(6.0, 5.0)
    assert list(sigma) == [0.7] * 3 and list(length) == [40.0] * 3


def test_frozen_field_reaches_a_downwind_drone_later():
    """Two drones 2 m apart along a 4 m/s wind meet the same gust 0.5 s apart."""
    env = wind.Environment(wind=(4.0, 0.0, 0.0), turbulence=wind.Turbulence(intensity=1.0, length_scale=20.0, seed=5))
    rate, n_t = 100.0, 2001
    pos = np.zeros((n_t, 2, 3))
    pos[:, 1, 0] = 2.0
    w = wind.wind_at(env, pos, rate)
    lag = 50  # samples: 2 m / 4 m/s = 0.5 s
    np.testing.assert_allclose(w[lag:, 1], w[:-lag, 0], atol=1e-12)
    assert np.std(w[:, 0, 0] - 4.0) > 0.3  # there are gusts
    side = np.zeros((n_t, 2, 3))
    side[:, 1, 1] = 2.0  # across the wind: the same gust at once
    ws = wind.wind_at(env, side, rate)
    np.testing.assert_array_equal(ws[:, 0], ws[:, 1])


def _windy(seed: int = 0, **extra) -> Scenario:
    data = {"n_drones": 3, "duration": 10, "params": {"drag": [0.25, 0.25, 0.25]},
            "environment": {"wind": [3.0, 1.0, 0.0], "turbulence": {"intensity": 0.8, "length_scale": 20, "seed": seed}}}  # fmt: skip
    data.update(extra)
    return Scenario.from_dict(data)


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_same_seed_same_flight_another_seed_another(model):
    a = run(_windy(1, model=model)).result.positions
    b = run(_windy(1, model=model)).result.positions
    c = run(_windy(2, model=model)).result.positions
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 1e-3
    calm = run(Scenario.from_dict({"n_drones": 3, "duration": 10, "model": model})).result.positions
    assert np.max(np.abs(a - calm)) > 1e-2  # the wind moves the drones


def test_linear_and_nonlinear_agree_in_a_light_wind():
    """The same light gusts on both models: their deviations from the still-air flight agree
    (the linear model is the nonlinear one's linearisation; the disturbance is small)."""
    light = {"environment": {"wind": [0.5, 0.0, 0.0], "turbulence": {"intensity": 0.2, "length_scale": 10, "seed": 4}}}
    dev = {}
    for model in ("linear", "nonlinear"):
        gusty = run(_windy(model=model, **light)).result.positions
        still = run(_windy(model=model, environment={})).result.positions
        dev[model] = gusty - still
    scale = np.max(np.abs(dev["linear"]))
    assert scale > 0.02
    assert np.max(np.abs(dev["linear"] - dev["nonlinear"])) < 0.1 * scale


def test_environment_is_validated_by_name_and_absent_from_still_air_files():
    with pytest.raises(InputError, match="environment.turbulence.*mean wind"):
        Scenario.from_dict({"environment": {"turbulence": {}}})
    with pytest.raises(InputError) as exc:
        Scenario.from_dict({"environment": {"wind": [1, 2, 40]}})
    assert exc.value.field == "environment.wind[2]" and "[-30, 30]" in exc.value.message
    with pytest.raises(InputError) as exc:
        Scenario.from_dict({"environment": {"wind": [1, 0, 0], "turbulence": {"length_scale": 0.1}}})
    assert exc.value.field == "environment.turbulence.length_scale"
    with pytest.raises(InputError) as exc:
        Scenario.from_dict({"params": {"drag": [0.1, -1, 0]}})
    assert exc.value.field == "params.drag[1]"
    assert "environment" not in Scenario().to_dict() and "drag" not in Scenario().to_dict()["params"]
    sc = _windy(3)
    assert Scenario.from_dict(sc.to_dict()) == sc


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_runs_are_the_separate_flights_of_their_seeds(model):
    """runs: 4 with seed 7 are, bit for bit, the four flights with seeds 7, 8, 9, 10 (drones fly
    independently, so stacking runs changes no arithmetic); runs: 1 with seed s is seed s's flight."""
    sc = _windy(7, model=model, runs=4)
    flight = run(sc)
    assert flight.spread is not None and flight.spread.seeds == (7, 8, 9, 10)
    singles = [run(_windy(7 + r, model=model)).result for r in range(4)]
    np.testing.assert_array_equal(flight.result.positions, singles[0].positions)
    errs = np.stack([r.tracking_error() for r in singles], axis=1).reshape(singles[0].t.size, -1)
    np.testing.assert_allclose(flight.spread.error_percentiles, np.percentile(errs, [5, 50, 95], axis=1).T, rtol=0, atol=0)
    for r, single in enumerate(singles):
        d = np.min(np.linalg.norm(single.positions[:, :, None] - single.positions[:, None], axis=3) + np.eye(3)[None] * 1e9)
        assert flight.spread.min_separation[r] == pytest.approx(d, rel=1e-12)
    assert run(_windy(7, model=model, runs=1)).spread is None


def test_runs_count_the_close_calls_and_say_so():
    sc = _windy(0, runs=6, n_drones=5, limits={"safety_distance": 1.2},
                environment={"wind": [4.0, 0.0, 0.0], "turbulence": {"intensity": 2.0, "length_scale": 5, "seed": 0}})
    f = run(sc)
    s = f.spread
    n_close = int(np.sum(s.close))
    assert 0 < n_close <= 6
    assert [bool(d < 1.2) for d in s.min_separation] == list(s.close)
    msg = [w.message for w in f.metrics.warnings if w.code == "runs"]
    assert msg and msg[0].startswith(f"in {n_close} of 6 runs two drones came within 1.2 m")


def test_wind_without_drag_warns_that_it_does_nothing():
    f = run(Scenario.from_dict({"duration": 5, "environment": {"wind": [2, 0, 0]}}))
    assert [w.code for w in f.metrics.warnings].count("still_air") == 1
    calm = run(Scenario.from_dict({"duration": 5}))
    np.testing.assert_array_equal(f.result.positions, calm.result.positions)
