"""Simulators: exact linear = solve_ivp; fixed-step nonlinear = tight solve_ivp;
vectorised = one drone at a time; divergence is a status, never NaN."""

import dataclasses
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import thesis_model as tm
from conftest import ROOT, SCENARIOS
from quadcore.controller import ControllerConfig, Poles, design
from quadcore.flight import prepare, run
from quadcore.model import hover_linearization
from quadcore.params import QuadParams
from quadcore.scenario import Scenario
from quadcore.simulate import PreparedFlight, simulate
from quadcore.start import Start
from quadcore.tracks import evaluate, make_track

P = QuadParams()


def _scenario(**kw):
    base = dict(
        n_drones=3,
        track=make_track("viviani", radius=4.0, angular_speed=0.3, height=6.0),
        start=Start(kind="ground"),
        duration=8.0,
        sample_rate=50.0,
    )
    base.update(kw)
    return Scenario(**base)


def _prepared(sc, model, estimator=None):
    return dataclasses.replace(prepare(sc.with_(model=model)), estimator=estimator)


def _fly(sc, model, estimator=None, **kw):
    return simulate(_prepared(sc, model, estimator), **kw)


def _closed_loop(sc, j, linear):
    """ẋ of drone j under the thesis controller, from the thesis's equations (``thesis_model``)."""
    f0 = prepare(sc)
    ctl, p = design(sc.poles), sc.params
    lin = hover_linearization(p)

    def f(t, s):
        ref = evaluate(f0.terms, np.array([t]), f0.lag)[0, j]
        u = tm.control(tm.errors(s, ref, p.g), ref, ctl, p)
        if linear:
            return lin.A @ s + lin.B @ u
        return tm.newton_euler(s, np.clip(tm.rotor_squares(u, p), 0.0, p.omega_limit**2), p)

    return f


def test_linear_exact_solution_equals_solve_ivp_of_the_state_model():
    sc = _scenario()
    res = _fly(sc, "linear", record_states=True)
    s0 = prepare(sc).start_states
    for j in range(sc.n_drones):
        sol = solve_ivp(_closed_loop(sc, j, True), (0, sc.duration), s0[j], t_eval=res.t, rtol=1e-11, atol=1e-11, method="DOP853")
        np.testing.assert_allclose(res.states[:, j, :], sol.y.T, atol=2e-8)


@pytest.mark.parametrize(
    "poles, start, tol",
    [
        # smooth flight: RK4 at h·max|p| = 0.1 is accurate to ~1e-6 m
        (Poles(), "reference", 1e-5),
        (Poles(x=(-4, -4.5, -5, -5.5), y=(-4, -4.5, -5, -5.5), z=(-5, -6), yaw=(-3, -3)), "reference", 1e-4),  # measured 3.4e-5
        # from the ground the rotors saturate (~4 % of the time): the clipped right-hand side
        # has kinks, which the refined steps bring to ~1e-4 m
        (Poles(), "ground", 3e-4),
    ],
)
def test_nonlinear_fixed_step_agrees_with_tight_solve_ivp(poles, start, tol):
    sc = _scenario(controller=ControllerConfig(poles=poles), start=Start(kind=start), duration=6.0)
    res = _fly(sc, "nonlinear", record_states=True)
    assert res.status == "ok"
    s0 = prepare(sc).start_states
    for j in range(sc.n_drones):
        sol = solve_ivp(_closed_loop(sc, j, False), (0, sc.duration), s0[j], t_eval=res.t, rtol=1e-10, atol=1e-10, method="DOP853")
        assert sol.success
        pos_err = np.abs(res.positions[:, j, :] - sol.y.T[:, [0, 2, 4]]).max()
        att_err = np.abs(res.attitudes[:, j, :] - sol.y.T[:, [6, 8, 10]]).max()
        assert pos_err < tol, pos_err  # m
        assert att_err < tol, att_err  # rad


def test_an_estimators_third_order_steps_agree_with_a_tight_solve_ivp_of_the_hybrid_system():
    """A Kalman filter measuring at every 10 ms sample forces 10 ms steps, 4x shorter than accuracy
    asks (h·max|p| = 0.025 ≤ RK3_STEP_TIMES_POLE): the loop takes Kutta's third-order steps there.
    Reference: solve_ivp (DOP853, tolerance 1e-11) of plant and estimate between measurements (the
    estimate predicted by the hover model, eq. 27, driven by the commanded input), the jump
    x̂ += K (x[outputs] + v − x̂[outputs]) at each; they agree to the RK4 test's 1e-5 m (measured
    0.9e-6 and 1.2e-6 m)."""
    from quadcore.sensing import design_estimator, measurement_noise, parse_sensing
    from quadcore.simulate import RK3_STEP_TIMES_POLE

    sc = _scenario(n_drones=2, start=Start(kind="reference"), duration=5.0, sample_rate=100.0)
    est = design_estimator(parse_sensing({"estimator": {"kind": "kalman"}, "noise": {"position": 0.02, "angles": 0.01}}, "sensing"),
                           sc.params, sc.sample_rate)  # fmt: skip
    assert est is not None and est.every == 1
    n_meas = int(round(sc.duration * sc.sample_rate))
    v = measurement_noise(est, n_meas, sc.n_drones, seed=3)
    res = _fly(sc, "nonlinear", record_states=True, estimator=est, noise=v)
    assert res.status == "ok" and res.order == 3 and 0.01 * design(sc.poles).fastest_rate <= RK3_STEP_TIMES_POLE
    f0 = prepare(sc)
    terms, lag, s0 = f0.terms, f0.lag, f0.start_states
    ctl, p = design(sc.poles), sc.params
    lin = hover_linearization(p)
    K, outputs = est.gain, list(est.outputs)
    for j in range(sc.n_drones):

        def f(t, y, j=j):
            x, xh = y[:12], y[12:]
            ref = evaluate(terms, np.array([t]), lag)[0, j]
            u = tm.control(tm.errors(xh, ref, p.g), ref, ctl, p)  # the controller sees the estimate
            ds = tm.newton_euler(x, np.clip(tm.rotor_squares(u, p), 0.0, p.omega_limit**2), p)
            return np.concatenate([ds, lin.A @ xh + lin.B @ u])

        y = np.concatenate([s0[j], s0[j]])
        worst = 0.0
        for k in range(len(res.t) - 1):
            sol = solve_ivp(f, (res.t[k], res.t[k + 1]), y, rtol=1e-11, atol=1e-11, method="DOP853")
            assert sol.success
            y = sol.y[:, -1]
            worst = max(worst, float(np.abs(res.states[k + 1, j] - y[:12])[[0, 2, 4]].max()))
            if k + 1 < len(res.t) - 1:  # the measurement at sample k + 1 (recorded before it)
                y[12:] += K @ (y[outputs] + v[k, j] - y[12 + np.array(outputs)])
        assert worst < 1e-5, worst  # m


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_vectorised_equals_one_drone_at_a_time(model):
    """Lanes of a block are independent: each drone of a 5-drone block flies bit for bit as alone."""
    sc = _scenario(n_drones=5)
    f = _prepared(sc, model)
    together = simulate(f, record_states=True)
    for j in range(sc.n_drones):
        t = f.terms
        one = type(t)(t.poly[j : j + 1], t.cos_amp[j : j + 1], t.sin_amp[j : j + 1], t.freqs)
        alone = simulate(PreparedFlight(model=model, params=P, design=f.design, terms=one, lag=f.lag[j : j + 1],
                                        start_states=f.start_states[j : j + 1], duration=sc.duration, sample_rate=sc.sample_rate),
                         record_states=True)  # fmt: skip
        np.testing.assert_array_equal(together.states[:, j], alone.states[:, 0])
        assert together.max_tilt[j] == alone.max_tilt[0]


def test_linear_errors_decay_as_the_poles_predict():
    """On a hovering reference the x error is e₁(t) = first row of exp(A_cl t) e₀: with one
    repeated pole −a the envelope falls like t³ e^{−a t}."""
    a = 1.5
    sc = _scenario(n_drones=1, controller=ControllerConfig(poles=Poles(x=(-a,) * 4)), start=Start(kind="positions", positions=((1.0, 0.0, 6.0),)),
                   track=make_track("line", speed=1e-9, height=6.0), duration=20.0)  # fmt: skip
    res = _fly(sc, "linear")
    err = res.references[:, 0, 0] - res.positions[:, 0, 0]
    t = res.t
    # e₁ from rest at offset −1: −(1 + a t + (a t)²/2 + (a t)³/6) e^{−a t}
    exact = -(1 + a * t + (a * t) ** 2 / 2 + (a * t) ** 3 / 6) * np.exp(-a * t)
    np.testing.assert_allclose(err, exact, atol=1e-9)


def test_thrust_limit_saturates_and_is_reported():
    fast = Poles(x=(-6, -6.5, -7, -7.5), y=(-6, -6.5, -7, -7.5), z=(-6, -7), yaw=(-3, -3))
    res = _fly(_scenario(controller=ControllerConfig(poles=fast)), "nonlinear", record_rotors=True)
    assert res.saturated_fraction.max() > 0
    assert res.rotor_speeds.max() <= P.omega_limit + 1e-9
    assert res.rotor_speeds.min() >= 0.0
    assert res.max_rotor_speed.max() > P.omega_limit  # what the controller asked for


def test_divergence_is_a_status_with_finite_data():
    wild = Poles(x=(-30, -32, -34, -36), y=(-30, -32, -34, -36), z=(-2, -3), yaw=(-2, -3))
    sc = _scenario(controller=ControllerConfig(poles=wild), start=Start(kind="ground"), duration=10.0)
    flight = run(sc)
    res = flight.result
    assert res.status == "diverged"
    assert res.diverged_at is not None and 0 < res.diverged_at < 10
    assert res.diverged_drones
    assert res.t[-1] < res.diverged_at
    for arr in (res.positions, res.attitudes, res.references):
        assert np.isfinite(arr).all()
    assert flight.metrics.warnings[0].code == "diverged"


def test_reference_start_on_a_hover_point_stays_put_in_both_models():
    """Hover is an equilibrium of the whole closed loop: zero error stays zero."""
    sc = _scenario(n_drones=2, track=make_track("line", speed=1e-12, height=4.0), start=Start(kind="reference"))
    for model in ("linear", "nonlinear"):
        res = _fly(sc, model)
        assert np.abs(res.references - res.positions).max() < 1e-9
        assert res.max_tilt.max() < 1e-9


def test_min_separation_matches_brute_force_on_a_wall_of_drones_in_columns():
    """A lattice wall (columns of drones at one x: the sweep's worst case) moving and jittering:
    the closest pair and each drone's first sample too close are the brute-force ones."""
    from quadcore.engine import separation

    rng = np.random.default_rng(11)
    cols, gap, n_t = 8, 1.0, 20
    base = np.array([[(j % cols) * gap, 0.0, (j // cols) * gap] for j in range(cols * cols)])
    pos = base[None] + np.linspace(0, 2, n_t)[:, None, None] * np.array([1.0, 0.3, 0.0]) + rng.normal(scale=0.2, size=(n_t, len(base), 3))
    close = np.empty(len(base), dtype=np.int64)
    d, k, i, j = separation.min_separation(np.ascontiguousarray(pos), n_t, 0.6, close)
    dist = np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=3)
    dist[:, np.arange(len(base)), np.arange(len(base))] = np.inf
    kk, ii, jj = np.unravel_index(np.argmin(dist), dist.shape)
    assert d == pytest.approx(dist.min(), rel=1e-12) and (k, i, j) == (kk, min(ii, jj), max(ii, jj))
    near = (dist < 0.6).any(axis=2)
    assert close.tolist() == np.where(near.any(axis=0), np.argmax(near, axis=0), -1).tolist()


def test_the_strip_sweep_gives_the_plain_sweeps_result_exactly_ties_included():
    """A wall's columns (many drones at one place along the sweep's axis) are swept strip by strip:
    on lattices in each plane whose coordinates are exact in binary (many pairs exactly equally
    close), moving, jittered by multiples of 1/8 m, one drone diverged (NaN), the closest pair, its
    sample and each drone's first close sample are the plain sweep's, and brute force's."""
    from quadcore.engine import separation

    rng = np.random.default_rng(21)
    cols, n_t = 12, 25
    n = cols * cols
    for plane in ((0, 2), (1, 2), (0, 1)):
        base = np.zeros((n, 3))
        base[:, plane[0]], base[:, plane[1]] = np.arange(n) % cols, np.arange(n) // cols
        # (swept by strips: n × the reach, 1 m at least, exceeds STRIP_WINDOW × the spread along the axis, 11 m)
        assert n * 1.0 > separation.STRIP_WINDOW * (cols - 1)
        for jitter, safety, diverged in ((0.0, 0.5, False), (0.25, 0.5, False), (0.5, 1.2, False), (0.5, 0.8, True)):
            pos = base[None] + np.linspace(0.0, 3.0, n_t)[:, None, None] * np.array([1.0, 0.5, 0.25])
            pos += np.round(rng.normal(scale=jitter, size=pos.shape) * 8) / 8
            if diverged:
                pos[n_t // 2 :, 7] = np.nan
            pos = np.ascontiguousarray(pos)
            got, want = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
            assert separation.strip_sweep(pos, n_t, safety, got) == separation.plain_sweep(pos, n_t, safety, want)
            np.testing.assert_array_equal(got, want)
            if not diverged:  # (and both are brute force's)
                dist = np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=3)
                dist[:, np.arange(n), np.arange(n)] = np.inf
                assert separation.min_separation(pos, n_t, safety, got)[0] == dist.min()
                near = (dist < safety).any(axis=2)
                np.testing.assert_array_equal(got, np.where(near.any(axis=0), np.argmax(near, axis=0), -1))
    # two pairs equally close, first met at sample 1, where the strips are 1 m wide (the lattice's best):
    # #14's partner #16 beside it in its strip (z 1.875) and #13 in the strip above (z 2.125), both
    # at x 2.25, #13 first in the order (it was at x = 1 at sample 0, #16 at 4): the plain sweep
    # meets #13 first, the strips meet #16 first and must keep #13
    lattice = np.stack([np.arange(36) % 6, np.zeros(36), np.arange(36) // 6], axis=1).astype(float)
    moved = lattice.copy()
    moved[14], moved[16], moved[13] = (2.0, 0.0, 1.875), (2.25, 0.25, 1.875), (2.25, 0.0, 2.125)
    pos = np.ascontiguousarray(np.stack([lattice, moved]))
    close = np.empty(36, dtype=np.int64)
    assert separation.strip_sweep(pos, 2, 0.3, close) == separation.plain_sweep(pos, 2, 0.3, close) == (0.125**0.5, 1, 13, 14)
    # a flight's check takes the strips for a big wall, not for a line of as many drones
    j = np.arange(separation.STRIP_DRONES, dtype=float)
    wall = np.stack([j % 16, np.zeros_like(j), j // 16], axis=1)
    line = np.stack([j, np.zeros_like(j), np.zeros_like(j)], axis=1)
    close = np.empty(len(j), dtype=np.int64)
    for p, strips in ((wall, True), (line, False), (wall[:-1], False)):  # (the last: one drone too few)
        p = np.ascontiguousarray(np.repeat(p[None], 3, axis=0))
        assert separation.by_strips(p, 3, 0.5, close[: p.shape[1]]) is strips


def test_a_big_flights_planned_paths_checked_in_a_thread_beside_give_the_same_metrics(monkeypatch):
    import quadcore.metrics as qm

    sc = Scenario.load(SCENARIOS / "fig14_viviani_v21.json").with_(duration=10.0)
    alone = run(sc).metrics
    monkeypatch.setattr(qm, "BESIDE_SAMPLES", 0)  # every flight: the planned paths in a thread of their own
    beside = run(sc).metrics
    for f in dataclasses.fields(alone):
        a, b = getattr(alone, f.name), getattr(beside, f.name)
        assert np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b, f.name
    assert alone.planned_min_separation is not None and alone.warnings  # (fig14's plan meets: a warning to compare)


def test_min_separation_matches_brute_force():
    from quadcore.engine import separation

    rng = np.random.default_rng(5)
    for n, spread in ((2, 1.0), (7, 2.0), (40, 3.0), (40, 0.2)):
        pos = rng.normal(size=(30, n, 3)) * spread
        close = np.empty(n, dtype=np.int64)
        d, k, i, j = separation.min_separation(pos, 30, 0.5, close)
        diff = pos[:, :, None, :] - pos[:, None, :, :]
        dist = np.linalg.norm(diff, axis=3)
        dist[:, np.arange(n), np.arange(n)] = np.inf
        kk, ii, jj = np.unravel_index(np.argmin(dist), dist.shape)
        assert d == pytest.approx(dist.min(), rel=1e-12)
        assert (k, i, j) == (kk, min(ii, jj), max(ii, jj))
        first = np.where((dist < 0.5).any(axis=2).any(axis=0), np.argmax((dist < 0.5).any(axis=2), axis=0), -1)
        np.testing.assert_array_equal(close, first)


def test_the_merge_sort_keeps_equal_keys_in_order_as_an_insertion_sort_does():
    from quadcore.engine import separation

    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 64, 1000):
        keys = rng.integers(0, max(n // 4, 1), size=n).astype(float)  # (many equal keys)
        order = rng.permutation(n).astype(np.int64)
        want = order[np.argsort(keys, kind="stable")]
        got_o, got_k = order.copy(), keys.copy()
        separation.merge_sort(got_o, got_k, np.empty(n, dtype=np.int64), np.empty(n))
        np.testing.assert_array_equal(got_o, want)
        np.testing.assert_array_equal(got_k, np.sort(keys, kind="stable"))


def test_the_closest_pair_of_a_turning_formation_matches_brute_force():
    """A line of drones turning about its middle reverses its order along the sweep's axis within a
    few samples (the insertion sort then hands over to the merge sort): the closest pair, its sample
    and each drone's first close sample are brute force's."""
    from quadcore.engine import separation

    rng = np.random.default_rng(9)
    n, n_t = 300, 40
    angle = np.linspace(0.0, np.pi, n_t)
    s = np.linspace(-15.0, 15.0, n)
    pos = np.stack([np.cos(angle)[:, None] * s, np.sin(angle)[:, None] * s, np.zeros((n_t, n))], axis=2)
    pos += rng.normal(scale=0.03, size=pos.shape)
    pos = np.ascontiguousarray(pos)
    close = np.empty(n, dtype=np.int64)
    d, k, i, j = separation.min_separation(pos, n_t, 0.12, close)
    dist = np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=3)
    dist[:, np.arange(n), np.arange(n)] = np.inf
    kk, ii, jj = np.unravel_index(np.argmin(dist), dist.shape)
    assert d == pytest.approx(dist.min(), rel=1e-12) and (k, i, j) == (kk, min(ii, jj), max(ii, jj))
    near = (dist < 0.12).any(axis=2)
    np.testing.assert_array_equal(close, np.where(near.any(axis=0), np.argmax(near, axis=0), -1))
    assert (close >= 0).sum() > 10


def test_concurrent_simulations_from_threads_agree():
    """The API and the GUI simulate from several threads at once (the flights' pool included)."""
    from concurrent.futures import ThreadPoolExecutor

    sc = _scenario(n_drones=40)
    want = {m: _fly(sc, m).positions for m in ("linear", "nonlinear")}
    with ThreadPoolExecutor(4) as pool:
        futures = [(m, pool.submit(_fly, sc, m)) for m in ("linear", "nonlinear") * 4]
        for m, f in futures:
            np.testing.assert_array_equal(f.result().positions, want[m])


def test_a_flight_in_chunks_on_the_pool_equals_it_in_one_thread_and_a_sweep_keeps_it_in_its_own(monkeypatch):
    """21 drones x 30 s nonlinear fly in chunks on the pool (enough work); inside
    ``flights_in_this_thread`` (a sweep's worker) the same flight stays in the calling thread."""
    import importlib
    import threading

    sim = importlib.import_module("quadcore.simulate")  # (the package's name ``simulate`` is the function)
    sc = _scenario(n_drones=21, duration=30.0, sample_rate=100.0)
    threads: list[str] = []
    loop = sim.nonlinear.fly

    def spy(*args):
        threads.append(threading.current_thread().name)
        return loop(*args)

    monkeypatch.setattr(sim.nonlinear, "fly", spy)
    monkeypatch.setattr(sim, "PARALLEL", True)
    pooled = _fly(sc, "nonlinear")
    assert len(threads) == min(sim.THREADS, 21) and all(t.startswith("quadcore-flight") for t in threads)
    threads.clear()
    with sim.flights_in_this_thread():
        alone = _fly(sc, "nonlinear")
    assert threads == [threading.current_thread().name]
    np.testing.assert_array_equal(pooled.positions, alone.positions)
    np.testing.assert_array_equal(pooled.attitudes, alone.attitudes)


def test_linear_rotor_speeds_follow_the_shared_input_law():
    """The linear loop reconstructs the state from errors and references held as structure of
    arrays: its rotor speeds must be what the one control law and the mixer give at every
    recorded state."""
    sc = _scenario(n_drones=4, duration=4.0)
    res = _fly(sc, "linear", record_states=True, record_rotors=True)
    f0 = prepare(sc)
    ctl = design(sc.poles)
    refs = evaluate(f0.terms, res.t, f0.lag)
    for k in range(0, len(res.t), 7):
        for j in range(sc.n_drones):
            u = tm.control(tm.errors(res.states[k, j], refs[k, j], P.g), refs[k, j], ctl, P)
            want = np.sqrt(np.clip(tm.rotor_squares(u, P), 0.0, P.omega_limit**2))
            np.testing.assert_allclose(res.rotor_speeds[k, j], want, rtol=1e-9)


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_tracking_error_is_the_distance_to_the_reference(model):
    res = _fly(_scenario(n_drones=5), model)
    err = res.tracking_error()
    assert err.shape == (len(res.t), 5) and not err.flags.writeable
    np.testing.assert_allclose(err, np.sqrt(((res.references - res.positions) ** 2).sum(axis=2)), rtol=1e-15, atol=0)
    assert res.tracking_error() is err  # computed once


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_no_metric_reports_a_time_after_the_data_end(model):
    """Pattern speed 6 diverges within a second on the nonlinear model; every time a metric or
    warning names lies within the data kept."""
    fast = Poles(x=(-6,) * 4, y=(-6,) * 4, z=(-6,) * 2, yaw=(-6,) * 2)
    sc = Scenario.load(ROOT / "scenarios" / "fig14_viviani_v21.json").with_(controller=ControllerConfig(poles=fast), model=model)
    f = run(sc)
    end = f.result.t[-1]
    if model == "nonlinear":
        assert f.result.status == "diverged" and end < 2.0
    assert f.metrics.max_tilt_time <= end and np.all(f.result.max_tilt_time <= end)
    assert f.metrics.min_separation_time is None or f.metrics.min_separation_time <= end
    if f.result.diverged_at is not None:  # the divergence itself happened within the step after the last sample
        assert end < f.result.diverged_at <= end + 1 / sc.sample_rate + 1e-12
    for w in f.metrics.warnings:
        if w.code == "diverged":
            continue
        if w.code == "plan_separation":  # the plan's verdict covers the whole plan, flown or not, and says so
            assert w.time == f.metrics.planned_separation_time and "the planned paths" in w.message
            continue
        for m in re.finditer(r"t = ([0-9.]+) s", w.message):
            assert float(m.group(1)) <= end + 0.005, w.message
        assert w.time is None or w.time <= end + 0.005, (w.code, w.time)
    assert np.all(np.diff(f.result.t) > 0) and all(round(x, 9) == x for x in f.result.t[:50])  # on the sample grid


def test_within_safety_is_the_brute_force_pairwise_check():
    from quadcore.metrics import Limits, within_safety

    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 60):
        pos = rng.uniform(-1.5, 1.5, (n, 3))
        d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(n) * 1e9
        for safety in (0.0, 0.3, 0.8):
            np.testing.assert_array_equal(within_safety(pos, Limits(safety_distance=safety)), d.min(axis=1) < safety)
        for radii in ((0.2, 0.3, 0.9), (1.0, 0.1, 0.1)):  # the ellipsoid: the same check in the frame scaled by 1/r
            e = np.linalg.norm((pos[:, None] - pos[None]) / np.array(radii), axis=2) + np.eye(n) * 1e9
            np.testing.assert_array_equal(within_safety(pos, Limits(safety_ellipsoid=radii)), e.min(axis=1) < 1.0)


def test_a_workspace_flight_equals_a_fresh_one_and_reuses_its_memory():
    """simulate.Workspace: the same flight bit for bit, written into the previous flight's memory
    (a larger flight grows it; a smaller one views the front of it)."""
    from quadcore.simulate import Workspace

    ws = Workspace()
    big = Scenario.load(SCENARIOS / "fig14_viviani_v21.json").with_(duration=6.0)
    small = Scenario.load(SCENARIOS / "fig09_circle_v3.json").with_(duration=4.0)
    a = run(big, workspace=ws)
    pos_a = a.result.positions.copy()
    assert np.array_equal(pos_a, run(big).result.positions)
    b = run(small, workspace=ws)
    assert np.shares_memory(a.result.positions, b.result.positions)  # the same memory, reused
    assert np.array_equal(b.result.positions, run(small).result.positions)
    assert b.metrics.steady_error == run(small).metrics.steady_error
    c = run(big, workspace=ws)
    assert np.array_equal(c.result.positions, pos_a) and c.result.positions.flags.c_contiguous
