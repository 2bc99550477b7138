"""Sensor noise and state estimators: the observer's poles, the Kalman filter's covariance against
python-control's prediction, and the flown estimation error against its closed form.

Statistical tolerances: a variance estimated from N samples of a process whose correlation
decays within c samples has a relative standard error of about √(2c/N); each check says its N, c.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from quadcore.controller import ControllerConfig
from quadcore.errors import InputError
from quadcore.flight import run
from quadcore.params import QuadParams
from quadcore.scenario import Scenario
from quadcore.sensing import CHAIN_STATES, design_estimator, measurement_noise, parse_sensing
from quadcore.simulate import PreparedFlight, simulate
from quadcore.tracks import TrackTerms

KALMAN = {"estimator": {"kind": "kalman"}, "noise": {"position": 0.02, "angles": 0.01}}


def test_observer_poles_are_the_requested_ones():
    poles = {"x": [-4.0, -5.0, [-6.0, 2.0], [-6.0, -2.0]], "y": [-3, -4, -5, -6], "z": [-5, -7], "yaw": [-8, -9]}
    for outputs in ("position", "full"):
        s = parse_sensing({"estimator": {"kind": "observer", "poles": poles}, "outputs": outputs, "rate": 50}, "sensing")
        est = design_estimator(s, QuadParams(drag=(0.25, 0.25, 0.25)), 100.0)
        assert est.every == 2 and est.period == pytest.approx(0.02)
        for name, want in poles.items():
            ch = est.chains[name]
            want_c = np.sort_complex(np.array([complex(*p) if isinstance(p, list) else complex(p) for p in want]))
            np.testing.assert_allclose(np.sort_complex(ch.poles), want_c, atol=1e-6)
            # independently: the error step Φ(I − K C) has eigenvalues e^{pT}
            z = np.linalg.eigvals(ch.Phi @ (np.eye(len(want)) - ch.K @ ch.C))
            np.testing.assert_allclose(np.sort_complex(z), np.sort_complex(np.exp(want_c * 0.02)), atol=1e-9)
        assert est.observability_rank == 12  # the thesis: observable from x, y, z, ψ


def test_kalman_filter_error_covariance_is_python_controls_prediction():
    """Each chain's filter against the process it was designed for: x_{k+1} = Φ x_k + w_k with
    w ~ N(0, Q), y = C x + v, v ~ N(0, R), x̂⁻_{k+1} = Φ x̂⁺_k, x̂⁺ = x̂⁻ + K (y − C x̂⁻). The
    empirical covariance of x − x̂⁻ is dlqe's P, that of x − x̂⁺ is (I − K C) P: 1,000 independent
    processes flown side by side for 400 steps from x = x̂ = 0, the last 200 counted (the errors'
    correlation dies within c ≲ 30 steps: 200,000 samples, relative error ≈ 1-2 %, checked at 8 %)."""
    import control

    est = design_estimator(parse_sensing(KALMAN, "sensing"), QuadParams(), 100.0)
    rng = np.random.default_rng(0)
    M, steps, counted = 1000, 400, 200
    for name, ch in est.chains.items():
        n = ch.A.shape[0]
        _L, P, _E = control.dlqe(ch.Phi, np.eye(n), ch.C, ch.Q, ch.R)
        w = rng.multivariate_normal(np.zeros(n), ch.Q, (steps, M))
        v = rng.normal(0.0, np.sqrt(np.diag(ch.R)), (steps, M, ch.C.shape[0]))
        x = np.zeros((M, n))
        xh = np.zeros((M, n))
        pre, post = [], []
        for k in range(steps):
            x = x @ ch.Phi.T + w[k]
            xh = xh @ ch.Phi.T
            if k >= steps - counted:
                pre.append(x - xh)
            xh = xh + (x @ ch.C.T + v[k] - xh @ ch.C.T) @ ch.K.T
            if k >= steps - counted:
                post.append(x - xh)
        emp_pre, emp_post = (np.cov(np.concatenate(e).T) for e in (pre, post))
        for emp, want in ((emp_pre, np.asarray(P)), (emp_post, ch.P_updated)):
            d = np.sqrt(np.diag(want))
            np.testing.assert_allclose(emp / np.outer(d, d), want / np.outer(d, d), atol=0.08, err_msg=name)
        np.testing.assert_allclose(ch.P, P, rtol=1e-9)


@pytest.mark.parametrize("rate", [100.0, 30.0])
def test_the_kalman_gain_and_observability_are_python_controls_to_the_bit(rate):
    """The design solves the Riccati equation without python-control (``sensing._dlqe``): its gain and
    covariance are ``control.dlqe``'s exactly, its observability matrix ``control.obsv``'s."""
    import control

    from quadcore.sensing import _dlqe, _observability

    est = design_estimator(parse_sensing(KALMAN, "sensing"), QuadParams(), rate)
    for name, ch in est.chains.items():
        n = ch.A.shape[0]
        L, P, _E = control.dlqe(ch.Phi, np.eye(n), ch.C, ch.Q, ch.R)
        L2, P2 = _dlqe(ch.Phi, ch.C, ch.Q, ch.R)
        np.testing.assert_array_equal(L2, np.asarray(L), err_msg=name)
        np.testing.assert_array_equal(P2, np.asarray(P), err_msg=name)
        np.testing.assert_array_equal(ch.P, P2, err_msg=name)
        np.testing.assert_array_equal(_observability(ch.A, ch.C), control.obsv(ch.A, ch.C), err_msg=name)


def _hover(model: str, sensing: dict, T: float = 300.0, seed: int = 1, rate: float = 100.0):
    p = QuadParams()
    design = ControllerConfig().designed()
    terms = TrackTerms.zeros(1, [0.3])
    terms.poly[0, 2, 0] = 3.0
    s0 = np.zeros((1, 12))
    s0[0, 4] = 3.0
    est = design_estimator(parse_sensing(sensing, "sensing"), p, rate)
    v = measurement_noise(est, int(T * rate) // est.every, 1, seed)
    r = simulate(PreparedFlight(model=model, params=p, design=design, terms=terms, lag=np.zeros(1), start_states=s0, duration=T,
                                sample_rate=rate, estimator=est), noise=v, record_states=True)  # fmt: skip
    return r, est


def test_flown_estimation_error_has_the_covariance_its_recursion_predicts():
    """Hovering with measurement noise only (no process noise), the estimate at each measurement
    (recorded before its correction) has the error ε⁻_{k+1} = Φ (I − K C) ε⁻_k + Φ K v, whose
    covariance solves the Lyapunov equation P = F P Fᵀ + Φ K R Kᵀ Φᵀ, F = Φ (I − K C): the kernel's
    flown estimate (linear model) has it (N = 30,000 samples, c ≲ 40: ±5 %, checked at 12 %), and
    the nonlinear model's estimate, flying the same noise, is within a few per cent of the linear one's."""
    r, est = _hover("linear", KALMAN)
    err = r.estimates[:, 0] - r.states[:, 0]
    for name, ch in est.chains.items():
        n = ch.A.shape[0]
        F = ch.Phi @ (np.eye(n) - ch.K @ ch.C)
        P = scipy.linalg.solve_discrete_lyapunov(F, ch.Phi @ ch.K @ ch.R @ ch.K.T @ ch.Phi.T)
        e = err[1000:, list(CHAIN_STATES[name])]
        np.testing.assert_allclose(np.var(e, axis=0), np.diag(P), rtol=0.12, err_msg=name)
    nl, _ = _hover("nonlinear", KALMAN)
    e_nl = nl.estimates[:, 0] - nl.states[:, 0]
    np.testing.assert_allclose(np.std(e_nl[1000:], axis=0), np.std(err[1000:], axis=0), rtol=0.05)


def test_a_noise_free_estimator_starting_at_the_truth_flies_the_perfect_flight():
    """On the linear model the estimator's model is exact: without noise or wind the estimate stays
    the state and the flight is the perfect-knowledge one (to rounding)."""
    sc = Scenario.from_dict({"n_drones": 3, "duration": 10, "model": "linear"})
    perfect = run(sc).result.positions
    for kind in ("observer", "kalman"):
        noisy = {"estimator": {"kind": kind}, "noise": {"position": 1e-300, "angles": 1e-300}}  # the Kalman filter needs noise > 0
        est = run(sc.with_(sensing=parse_sensing(noisy, "sensing"))).result.positions
        np.testing.assert_allclose(est, perfect, atol=1e-9)


def test_noise_moves_the_drones_seeds_reproduce_and_runs_are_their_flights():
    data = {"n_drones": 3, "duration": 8, "model": "nonlinear", "sensing": {**KALMAN, "seed": 4}}
    a = run(Scenario.from_dict(data)).result.positions
    b = run(Scenario.from_dict(data)).result.positions
    c = run(Scenario.from_dict({**data, "sensing": {**KALMAN, "seed": 5}})).result.positions
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 1e-4
    many = run(Scenario.from_dict({**data, "runs": 3}))
    assert many.spread is not None and many.spread.seeds == (4, 5, 6)
    np.testing.assert_array_equal(many.result.positions, a)
    second = run(Scenario.from_dict({**data, "sensing": {**KALMAN, "seed": 5}}))
    np.testing.assert_allclose(many.spread.min_separation[1], second.metrics.min_separation, rtol=1e-12)


@pytest.mark.parametrize("per_chunk", [1, 2])
def test_runs_flown_in_several_chunks_are_the_runs_flown_at_once(monkeypatch, per_chunk):
    """Each chunk of runs gets its own runs' noise (drawn on the pool while its wind is made); chunks
    of two or more runs fly in the previous chunk's memory, which leaves run 0's flight as it was."""
    from quadcore import flight as scn

    data = {"n_drones": 3, "duration": 8, "model": "nonlinear", "runs": 5, "sensing": {**KALMAN, "seed": 4},
            "params": {"drag": [0.25, 0.25, 0.25]}, "environment": {"wind": [3.0, 0.0, 0.0], "turbulence": {"seed": 2}}}  # fmt: skip
    once = run(Scenario.from_dict(data))
    monkeypatch.setattr(scn, "MAX_STACK", per_chunk * 3 * 801)  # per_chunk runs a chunk
    chunked = run(Scenario.from_dict(data))
    np.testing.assert_array_equal(chunked.result.positions, once.result.positions)
    np.testing.assert_array_equal(chunked.spread.error_percentiles, once.spread.error_percentiles)
    np.testing.assert_array_equal(chunked.spread.min_separation, once.spread.min_separation)


def test_measuring_every_state_estimates_better_than_positions_alone():
    pos, _ = _hover("linear", KALMAN, T=60.0)
    full, _ = _hover("linear", {**KALMAN, "outputs": "full", "noise": {"position": 0.02, "velocity": 0.02, "angles": 0.01, "rates": 0.02}}, T=60.0)
    e_pos = np.std((pos.estimates - pos.states)[500:, 0], axis=0)
    e_full = np.std((full.estimates - full.states)[500:, 0], axis=0)
    assert e_full[1] < e_pos[1] and e_full[8] < e_pos[8]  # velocity and pitch


def test_sensing_is_validated_by_name():
    cases = [({"estimator": {"kind": "kalman"}}, "sensing.noise.position"),
             ({"estimator": {"kind": "kalman"}, "outputs": "full", "noise": {"position": 1, "angles": 1}}, "sensing.noise.velocity"),
             ({"rate": 30}, "sensing.rate"),
             ({"estimator": {"kind": "observer", "poles": {"z": [-1, -1]}}}, "sensing.estimator.poles.z[1]"),
             ({"estimator": {"kind": "observer", "poles": {"z": [-1]}}}, "sensing.estimator.poles.z"),
             ({"estimator": {"kind": "observer", "poles": {"yaw": [-1, 0.5]}}}, "sensing.estimator.poles.yaw[1]"),
             ({"estimator": {"kind": "luenberger"}}, "sensing.estimator.kind"),
             ({"noise": {"position": -1}}, "sensing.noise.position")]  # fmt: skip
    for data, field in cases:
        with pytest.raises(InputError) as exc:
            Scenario.from_dict({"sensing": data})
        assert exc.value.field == field, (data, exc.value)
    assert "sensing" not in Scenario().to_dict()
    sc = Scenario.from_dict({"sensing": {**KALMAN, "rate": 50}})
    assert Scenario.from_dict(sc.to_dict()) == sc


def test_an_observer_is_refused_only_past_ten_time_constants_between_measurements_and_placed_within():
    """The rule the schema's description states: |p| ≤ 10 × the measurement rate. At the bound the
    default poles (fastest 9 rad/s) are placed, just past it the rate is refused, naming it (or the
    sample rate when every sample is measured); random designs inside the rule are all placed: each
    error step M = Φ(I − K C) is a root of the polynomial with roots e^(pT) (Cayley–Hamilton: the
    product of M − e^(pT) I vanishes; its eigenvalues themselves, near 0 here, are ill-conditioned)."""
    observer = {"estimator": {"kind": "observer"}}
    Scenario.from_dict({"sample_rate": 90.0, "sensing": {**observer, "rate": 0.9}})  # 9 rad/s at 0.9 Hz
    for data, field in (({"sample_rate": 90.0, "sensing": {**observer, "rate": 0.5}}, "sensing.rate"),
                        ({"sample_rate": 0.5, "sensing": observer}, "sample_rate")):  # fmt: skip
        with pytest.raises(InputError) as exc:
            Scenario.from_dict(data)
        assert exc.value.field == field and "at least 0.9 Hz" in str(exc.value), exc.value
    rng, worst = np.random.default_rng(5), []
    for _ in range(60):
        fastest = 10 ** rng.uniform(-0.5, 2.3)  # rad/s: 0.3 to 200
        rate = fastest / (10.0 * rng.uniform(0.2, 1.0))
        poles = {name: sorted((-fastest * rng.uniform(0.05, 1.0, k)).tolist()) for name, k in (("x", 4), ("y", 4), ("z", 2), ("yaw", 2))}
        poles["x"][0] = -fastest
        outputs = str(rng.choice(["position", "full"]))
        s = parse_sensing({"estimator": {"kind": "observer", "poles": poles}, "outputs": outputs, "rate": rate}, "sensing")
        est = design_estimator(s, QuadParams(), rate)
        for name, want in poles.items():
            ch = est.chains[name]
            M = ch.Phi @ (np.eye(len(want)) - ch.K @ ch.C)
            q = np.eye(len(want))
            for z in np.exp(np.array(want) / rate):
                q = q @ (M - z * np.eye(len(want)))
            worst.append(np.abs(q).max() / max(1.0, np.abs(M).max()) ** len(want))
    print(f"largest |q(M)| / max(1, |M|)^n: {max(worst):.1e}")
    assert max(worst) < 1e-9


def test_measurements_every_few_samples_fly_the_same_in_both_models():
    """Measuring every 4th sample, the nonlinear loop takes macro steps that end on measurements
    (and interpolates the samples between): its estimate's error matches the linear model's."""
    slow = {**KALMAN, "rate": 25.0}
    lin, est = _hover("linear", slow, T=120.0)
    nl, _ = _hover("nonlinear", slow, T=120.0)
    assert est.every == 4 and nl.step > 0.01  # longer steps than one sample
    e_lin = (lin.estimates - lin.states)[400:, 0]
    e_nl = (nl.estimates - nl.states)[400:, 0]
    np.testing.assert_allclose(np.std(e_nl, axis=0)[[0, 2, 4, 10]], np.std(e_lin, axis=0)[[0, 2, 4, 10]], rtol=0.05)
