"""Gain designs beyond placed poles: LQR, pole scaling, integral action, flat feedforward,
robustness to a drone that differs from the design. Each against python-control, a closed form
or the nonlinear model itself."""

import itertools
import math
import subprocess
import sys
from dataclasses import replace

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import thesis_model as tm
from conftest import ROOT, SCENARIOS
from quadcore import InputError, Scenario, run
from quadcore.controller import CHAINS, ControllerConfig, LqrWeights, Poles, StateWeights, chain_matrices, error_system
from quadcore.engine.law import flat_state
from quadcore.flight import prepare
from quadcore.layout import pack_params
from quadcore.params import QuadParams
from quadcore.robustness import flown_eigenvalues, margins
from quadcore.start import Start
from quadcore.tracks import evaluate, make_track
from quadcore.tune import fastest_safe, judge

Q = {"x": (100.0, 30.0, 5.0, 0.5), "y": (50.0, 10.0, 2.0, 1.0), "z": (9.0, 2.0), "yaw": (4.0, 1.0)}
R = {"x": 0.5, "y": 2.0, "z": 1.0, "yaw": 0.1}


def _lqr_config(**kw):
    return ControllerConfig(design="lqr", lqr=LqrWeights(q=StateWeights(**Q), r=replace(LqrWeights().r, **R)), **kw)


def test_lqr_gains_are_python_controls_and_the_poles_eig_of_a_minus_bk():
    d = _lqr_config().designed()
    A, B = error_system()
    for name, n in CHAINS.items():
        a, b = chain_matrices(n)
        K, _S, E = control.lqr(a, b, np.diag(Q[name]), np.array([[R[name]]]))
        np.testing.assert_allclose(d.gains[name], np.ravel(K), rtol=1e-12)
        want = np.sort_complex(np.linalg.eigvals(a - b @ np.asarray(K)))
        np.testing.assert_allclose(np.sort_complex(np.asarray(getattr(d.poles, name))), want, rtol=1e-9)
        np.testing.assert_allclose(np.sort_complex(np.ravel(E)), want, rtol=1e-9)
    # the reported poles are the eigenvalues of the assembled A′ − B′K
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A - B @ d.K)), np.sort_complex(d.poles.all()), rtol=1e-9)


@pytest.mark.parametrize("kind", ["poles", "lqr"])
@pytest.mark.parametrize("integral", [False, True])
@pytest.mark.parametrize("scale", [2.5, 1e-3])  # (1e-3: the smallest allowed)
def test_pole_scale_scales_every_pole_exactly(kind, integral, scale):
    base = ControllerConfig(design=kind, integral=integral)
    fast = ControllerConfig(design=kind, integral=integral, pole_scale=scale)
    a, b = base.designed(), fast.designed()
    np.testing.assert_allclose(np.sort_complex(b.closed_loop_eigenvalues()), np.sort_complex(scale * a.closed_loop_eigenvalues()), rtol=1e-8)
    assert len(b.closed_loop_eigenvalues()) == (16 if integral else 12)


def test_integral_action_leaves_no_steady_error_under_a_constant_disturbance():
    """A constant disturbance d in the velocity error's derivative (a force: wind, a mass error).
    Closed form without integral action: ė₂ = e₃ + d = 0, ė₄ = −k·e = 0 ⇒ e₁ = k₃ d / k₁; with
    integral action ∫e₁ settles only at e₁ = 0."""
    d = 0.3
    for integral in (False, True):
        ctl = ControllerConfig(integral=integral).designed()
        for name in ("x", "y"):
            A = ctl.chain_closed_loop(name)
            idx = 1 if integral else 0  # e₁ in chain order
            bd = np.zeros(A.shape[0])
            bd[idx + 1] = d  # into ė₂
            e_ss = np.linalg.solve(A, -bd)
            k = ctl.gains[name][1:] if integral else ctl.gains[name]
            if integral:
                assert abs(e_ss[idx]) < 1e-12
            else:
                assert e_ss[idx] == pytest.approx(k[2] * d / k[0], rel=1e-12)


def _line_flight(controller, *, params=None, duration=40.0):
    sc = Scenario(n_drones=1, track=make_track("line", height=2.0, speed=0.5), start=Start(kind="reference"),
                  controller=controller, duration=duration, sample_rate=50.0, params=params or QuadParams())  # fmt: skip
    return run(sc)


def test_a_heavier_drone_sags_as_predicted_and_integral_action_removes_it():
    """Flown 20 % heavier than designed (nonlinear model): the hover feedforward lifts m_n g, so
    ε₃ = g(1 − m_t/m_n) and the height error settles at g (m_t/m_n − 1) / k_z1; with integral
    action it settles at zero."""
    nominal, heavy = QuadParams(), QuadParams(m=0.468 * 1.2)
    plain = ControllerConfig(design_params=nominal)
    f = _line_flight(plain, params=heavy)
    kz1 = plain.designed().gains["z"][0]
    want = 9.81 * (1.2 - 1.0) / kz1
    z_err = f.result.references[-1, 0, 2] - f.result.positions[-1, 0, 2]
    assert z_err == pytest.approx(want, rel=1e-4)
    fi = _line_flight(ControllerConfig(design_params=nominal, integral=True), params=heavy)
    assert abs(fi.result.references[-1, 0, 2] - fi.result.positions[-1, 0, 2]) < 1e-5
    assert fi.metrics.final_error < 1e-5


def test_the_linear_model_with_integral_action_is_the_exact_solution_of_its_error_ode():
    """The compiled exact step (16 error states by chain blocks) against a tight solve_ivp of
    ė = (A′ − B′K) e from the start errors, the integrals starting at zero."""
    sc = Scenario.load(SCENARIOS / "fig09_circle_v3.json").with_(model="linear", start=Start(kind="ground"), duration=10.0)
    poles = {name: (*getattr(sc.poles, name), -1.3) for name in CHAINS}
    sc = sc.with_(controller=ControllerConfig(integral=True, poles=Poles(**poles)))
    f = run(sc)
    ctl = sc.controller.designed()
    ref0 = f.result.references[0]
    pf = prepare(sc)
    s0 = pf.start_states
    full_ref0 = evaluate(pf.terms, np.zeros(1), pf.lag)[0]
    for j in range(sc.n_drones):
        e0 = np.zeros(16)
        e0[:12] = tm.errors(s0[j], full_ref0[j], sc.params.g)  # eqs. 31-34; the integrals start at 0
        sol = solve_ivp(lambda _t, e: ctl.A_cl @ e, (0, sc.duration), e0, t_eval=f.result.t, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(f.result.references[:, j] - f.result.positions[:, j], sol.y[[0, 4, 8]].T, atol=1e-8)
    assert np.abs(ref0 - f.result.positions[0]).max() > 1.0  # a real transient


def test_flat_reference_is_an_exact_inverse_of_the_newton_euler_model():
    """The flat state and input fed to the model give the reference's acceleration exactly and
    the flat angles' own second derivatives (central differences of the flat rates)."""
    p = QuadParams()
    packed = pack_params(p)
    tr = make_track("viviani", radius=6.0, angular_speed=0.5, height=3.0)
    terms = tr.terms(np.array([1.5]), "radius")
    lag = np.zeros(1)
    h = 1e-4
    for t in (0.3, 2.0, 7.7):
        refs = evaluate(terms, np.array([t - h, t, t + h]), lag)[:, 0]  # (3, 4, 5)
        out = np.empty((3, 16))
        for i in range(3):
            flat_state(np.ascontiguousarray(refs[i]), packed, out[i])
        s, uff = out[1, :12], out[1, 12:]
        ds = tm.newton_euler(s, tm.rotor_squares(uff, p), p)  # the thesis's model (not the engine's)
        np.testing.assert_allclose(ds[[1, 3, 5]], refs[1][:3, 2], rtol=1e-10, atol=1e-12)  # ẍ, ÿ, z̈ of the reference
        for angle, rate in ((6, 7), (8, 9)):
            assert out[1, rate] == pytest.approx((out[2, angle] - out[0, angle]) / (2 * h), rel=1e-6, abs=1e-9)
            assert ds[rate] == pytest.approx((out[2, rate] - out[0, rate]) / (2 * h), rel=1e-5, abs=1e-8)


def test_flat_feedforward_brings_fig14_below_5_mm_where_hover_leaves_5_cm():
    sc = Scenario.load(SCENARIOS / "fig14_viviani_v21.json").with_(model="nonlinear", start=Start(kind="reference"))
    hover = run(sc)
    flat = run(sc.with_(controller=replace(sc.controller, feedforward="flat")))
    assert hover.metrics.steady_error > 0.04
    assert flat.metrics.steady_error < 0.005
    assert flat.result.status == "ok"


def test_flat_feedforward_leaves_the_linear_model_as_it_is():
    sc = Scenario.load(SCENARIOS / "fig12_viviani_v3.json").with_(model="linear")
    a, b = run(sc), run(sc.with_(controller=replace(sc.controller, feedforward="flat")))
    np.testing.assert_array_equal(a.result.positions, b.result.positions)


def test_margins_equal_python_controls_on_the_loop_transfer_function():
    """L(s) = (kₙ sⁿ⁻¹ + … + k₁)/sⁿ for a chain of n integrators, built as a polynomial here."""
    for cfg in (ControllerConfig(), _lqr_config(), ControllerConfig(integral=True)):
        d = cfg.designed()
        got = margins(d, QuadParams())
        for name in CHAINS:
            k = d.gains[name]
            n = len(k)
            gm, pm, _sm, wpc, wgc, _ = control.stability_margins(control.tf(k[::-1], np.r_[1.0, np.zeros(n)]))
            m = got[name]
            assert m.phase_margin == pytest.approx(pm, rel=1e-6)
            assert m.gain_crossover == pytest.approx(wgc, rel=1e-6)
            assert m.delay_margin == pytest.approx(math.radians(pm) / wgc, rel=1e-6)
            if math.isfinite(gm):
                assert m.gain_margin == pytest.approx(gm, rel=1e-6)
            else:
                assert m.gain_margin is None
            # |L(jω)| = 1 at the crossover, independently of python-control
            jw = 1j * m.gain_crossover
            assert abs(np.polyval(k[::-1], jw) / jw**n) == pytest.approx(1.0, rel=1e-6)


def _stable(A, B, K, k):
    return bool(np.all(np.linalg.eigvals(A - k * B @ K).real < 0))


def _boundary(A, B, K, lo, hi):
    """The loop-gain factor in (lo, hi) where stability changes (bisection on the eigenvalues)."""
    s_lo = _stable(A, B, K, lo)
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if _stable(A, B, K, mid) == s_lo:
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi)


@pytest.mark.parametrize("cfg", [ControllerConfig(), ControllerConfig(integral=True), _lqr_config()], ids=["poles", "integral", "lqr"])
def test_upper_and_lower_gain_margins_bound_the_stable_loop_gains_found_from_the_eigenvalues(cfg):
    """The dB margins from python-control's every phase crossover equal the loop-gain factors where
    eig(A − k B K) crosses into the right half-plane, found by bisection on k."""
    from quadcore.robustness import flown_chain

    d = cfg.designed()
    # (with or without the rotors' lag every chain's loop has relative degree 1 or 2: no gain destabilises
    # it from above, so the upper margin is +∞ throughout; the lower one is finite for the x and y chains)
    lagged = QuadParams(rotor_time_constant=0.05)
    seen_lower = False
    for params, name in itertools.product((QuadParams(), lagged), CHAINS):
        m = margins(d, params)[name]
        A, B, K = flown_chain(d, name, params, None)
        assert _stable(A, B, K, 1.0)
        seen_lower |= m.lower_gain is not None
        if m.lower_gain is None:  # stable for every factor down to ~0 and up to far
            assert _stable(A, B, K, 1e-4) and m.lower_db is None
        else:
            k_lo = _boundary(A, B, K, 1e-6, 1.0)
            assert m.lower_gain == pytest.approx(k_lo, rel=1e-6) and m.lower_db == pytest.approx(20 * math.log10(k_lo), abs=1e-5)
            assert m.lower_db < 0 and not _stable(A, B, K, 0.9 * k_lo) and _stable(A, B, K, 1.1 * k_lo)
        if m.upper_gain is None:
            assert _stable(A, B, K, 1e4) and m.upper_db is None
        else:
            k_hi = _boundary(A, B, K, 1.0, 1e6)
            assert m.upper_gain == pytest.approx(k_hi, rel=1e-6) and m.upper_db > 0
    assert seen_lower


def test_flown_poles_are_the_nonlinear_closed_loops_jacobian_at_its_equilibrium():
    """A drone 20 % heavier, with other inertias and rotors than designed: the flown poles of
    the robustness analysis equal the eigenvalues of the numerically linearised nonlinear closed
    loop (the thesis's equations, ``thesis_model``: the controller computes with the design's
    parameters, the drone flown has its own) at its hover."""
    n = QuadParams()
    t = QuadParams(m=0.468 * 1.2, Ixx=4.856e-3 * 0.8, Iyy=4.856e-3 * 1.3, Izz=8.801e-3 * 0.9, k=2.98e-6 * 1.1, l=0.2, b=1.0e-7)
    cfg = ControllerConfig(design_params=n)
    d = cfg.designed()
    ref = np.zeros((4, 5))
    ref[2, 0] = 5.0
    eps3 = n.g - t.m * t.g * n.k / (t.k * n.m)  # the thrust balance
    s_eq = np.zeros(12)
    s_eq[4] = 5.0 + eps3 / d.gains["z"][0]

    def f(s):
        u = tm.control(tm.errors(s, ref, n.g), ref, d, n)
        return tm.newton_euler(s, np.clip(tm.rotor_squares(u, n), 0.0, t.omega_limit**2), t)

    assert np.max(np.abs(f(s_eq))) < 1e-9  # it is the equilibrium
    J = np.empty((12, 12))
    for i in range(12):
        dx = np.zeros(12)
        dx[i] = 1e-6
        J[:, i] = (f(s_eq + dx) - f(s_eq - dx)) / 2e-6
    want = np.sort_complex(np.linalg.eigvals(J))
    got = np.sort_complex(flown_eigenvalues(d, t, n))
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    assert not np.allclose(got, np.sort_complex(d.closed_loop_eigenvalues()))  # the drone does differ


@pytest.mark.parametrize(
    "controller, field, phrase",
    [
        ({"design": "lqr", "lqr": {"q": {"x": [1, 1, -1, 1]}}}, "controller.lqr.q.x[2]", "positive"),
        ({"design": "lqr", "lqr": {"q": {"z": [1, 1, 1]}}}, "controller.lqr.q.z", "exactly 2 weights"),
        ({"design": "lqr", "integral": True, "lqr": {"q": {"z": [1, 1]}}}, "controller.lqr.q.z", "exactly 3 weights"),
        ({"integral": True, "poles": {"x": [-1, -2, -3, -4]}}, "controller.poles.x", "exactly 5 poles"),
        ({"design": "lqr", "lqr": {"r": {"yaw": 0}}}, "controller.lqr.r.yaw", "[1e-06, 1e+06]"),
        ({"design": "lqr", "lqr": {"r": {"roll": 1}}}, "controller.lqr.r.roll", "unknown field"),
        ({"design": "hinf"}, "controller.design", "allowed: ['poles', 'lqr']"),
        ({"feedforward": "exact"}, "controller.feedforward", "allowed: ['hover', 'flat']"),
        ({"integral": "yes"}, "controller.integral", "true or false"),
        ({"pole_scale": 150}, "controller.pole_scale", "must be in [0.001, 100]"),
        ({"design": "lqr", "pole_scale": 2.2e-313}, "controller.pole_scale", "must be in [0.001, 100]"),  # (its weights × s^(2k) were 0)
        ({"pole_scale": 95}, "controller.pole_scale", "the fastest pole"),
        ({"design_params": {"m": -1}}, "controller.design_params.m", "must be in"),
    ],
)
def test_bad_controller_fields_are_refused_by_name(controller, field, phrase):
    with pytest.raises(InputError) as err:
        Scenario.from_dict({"controller": controller})
    assert err.value.field == field
    assert phrase in str(err.value)


def test_the_linear_model_refuses_a_drone_other_than_the_design():
    with pytest.raises(InputError) as err:
        run(Scenario.from_dict({"model": "linear", "controller": {"design_params": {"m": 0.5}}, "duration": 2}))
    assert err.value.field == "controller.design_params"


def test_controller_json_round_trips_and_stays_short():
    sc = Scenario.from_dict({"controller": {"design": "lqr", "integral": True, "feedforward": "flat", "pole_scale": 1.5,
                                            "design_params": {"m": 0.5}}})  # fmt: skip
    d = sc.to_dict()["controller"]
    assert d["lqr"]["q"]["x"] == [256.0, 64.0, 16.0, 4.0, 1024.0]  # the integral default: poles of magnitude 2
    assert Scenario.from_dict(sc.to_dict()) == sc
    assert "lqr" not in Scenario().to_dict()["controller"] and "design_params" not in Scenario().to_dict()["controller"]


# --- the fastest safe design ---------------------------------------------------------------------


def _judged(sc, scale, max_saturation=0.05):
    return judge(run(sc.with_(model="nonlinear", controller=replace(sc.controller, pole_scale=scale))), max_saturation)[0]


# the designer's first design until December 2026: a 21-drone V starting on the ground below its places
# with no take-off, whose tilt and rotor limits bind (today's default is safe at every pole speed)
BELOW = ROOT / "tests" / "data" / "v21_below_no_takeoff.json"


@pytest.mark.parametrize("path, design", [(BELOW, "poles"), (SCENARIOS / "fig09_circle_v3.json", "lqr")])
def test_a_tuned_design_keeps_every_limit_and_5_percent_faster_breaks_the_one_reported(path, design):
    name = path.stem
    sc = Scenario.load(path)
    sc = sc.with_(controller=replace(sc.controller, design=design))
    r = fastest_safe(sc, time_limit=20.0)
    print(f"{name} ({design}): {r.message}; {len(r.trials)} flights in {r.elapsed:.2f} s")
    assert r.pole_scale is not None and r.converged
    assert _judged(sc, r.pole_scale) == ()  # every limit kept, flown again independently of the search
    broken = _judged(sc, r.pole_scale * 1.05)
    assert r.binding and set(r.binding) <= set(broken)
    assert r.scenario.controller.pole_scale == r.pole_scale and r.scenario.model == sc.model


def test_tune_reports_a_design_that_no_speed_makes_safe():
    r = fastest_safe(Scenario.load(SCENARIOS / "fig14_viviani_v21.json"), time_limit=20.0)
    assert r.pole_scale is None and r.scenario is None and "separation" in r.binding  # the thesis's Viviani meeting
    # the planned paths themselves meet: one flight says so, and says what would part them
    assert "plan_separation" in r.binding and len(r.trials) == 1 and r.converged
    assert "no controller can fix that" in r.message and "offset_mode 'normal'" in r.message


def test_tune_names_the_least_unsafe_speed_when_none_is_safe():
    # a safety distance just past what the V flies at any speed, with a plan that keeps it: the
    # answer is the trial least past its limits, by the share stated
    from quadcore.tune import excess

    sc = Scenario.load(BELOW)
    sc = sc.with_(limits=replace(sc.limits, safety_distance=0.585))
    r = fastest_safe(sc, time_limit=30.0)
    assert r.pole_scale is None and "plan_separation" not in r.binding
    least = min(r.trials, key=lambda t: t.excess)
    assert f"the least unsafe: pole_scale {least.pole_scale:.4g}" in r.message and f"{100 * least.excess:.0f} % past" in r.message
    flown = run(sc.with_(controller=replace(sc.controller, pole_scale=least.pole_scale)))
    assert excess(flown, 0.05) == least.excess > 0  # flown again: the same share


def _stopped_after(k):
    """A clock for the searches that reads 0 s until k trials have been flown and an hour after,
    and the progress callback that counts them: a search stopped by its time limit at trial k."""
    flown = [0]

    def clock():
        return 0.0 if flown[0] < k else 3600.0

    def progress(_trial):
        flown[0] += 1

    return clock, progress


def test_a_tune_stopped_by_its_time_limit_at_any_trial_answers(monkeypatch):
    # the search once failed (a KeyError, a 500 over the API) when the limit stopped its scan before it
    # had flown the top of the bracket; here the limit strikes after each trial in turn
    sc = Scenario.load(BELOW)
    full = fastest_safe(sc, time_limit=20.0)
    assert full.converged and full.pole_scale is not None
    import quadcore.tune as tune

    for k in range(1, len(full.trials) + 1):
        clock, progress = _stopped_after(k)
        monkeypatch.setattr(tune, "_clock", clock)
        r = fastest_safe(sc, time_limit=0.1, progress=progress)
        assert len(r.trials) <= k + 1  # one more at most: the 5 % check of a bracket already closed
        flown = {t.pole_scale: t for t in r.trials}
        if r.pole_scale is not None:  # the answer is a flight the search found safe
            assert flown[r.pole_scale].safe and r.scenario.controller.pole_scale == r.pole_scale
        if k < len(full.trials) - 1:
            assert not r.converged and ("ran out of time" in r.message or "stopped after" in r.message or r.pole_scale is None)
        assert [t.pole_scale for t in r.trials][:k] == [t.pole_scale for t in full.trials][:k]  # the same search, cut short


def test_a_change_search_stopped_by_its_time_limit_at_any_trial_answers(monkeypatch):
    import quadcore.tune as tune
    from quadcore.tune import shortest_safe_change

    sc = Scenario.from_dict({"n_drones": 6, "duration": 10.0, "start": {"kind": "reference"},
                             "formation_changes": [{"at": 2.0, "duration": 3.0, "formation": {"shape": "line", "spacing": 1.0}}]})  # fmt: skip
    full = shortest_safe_change(sc, 0, time_limit=60.0)
    assert full.duration is not None and len(full.trials) >= 3
    for k in range(1, len(full.trials) + 1):
        clock, progress = _stopped_after(k)
        monkeypatch.setattr(tune, "_clock", clock)
        r = shortest_safe_change(sc, 0, time_limit=0.1, progress=progress)
        assert len(r.trials) <= k + 1
        if r.duration is not None:
            assert {t.duration: t for t in r.trials}[r.duration].safe
        assert [t.duration for t in r.trials][:k] == [t.duration for t in full.trials][:k]


def test_tune_over_the_api_and_the_cli(tmp_path):
    from fastapi.testclient import TestClient

    from app.api import create_app

    client = TestClient(create_app())
    body = Scenario.load(SCENARIOS / "fig09_circle_v3.json").to_dict()
    ok = client.post("/api/tune", json=body)
    assert ok.status_code == 200, ok.text
    got = ok.json()
    assert got["pole_scale"] == pytest.approx(fastest_safe(Scenario.from_dict(body)).pole_scale, rel=1e-12)
    assert got["binding"] and got["scenario"]["controller"]["pole_scale"] == got["pole_scale"]
    bad = client.post("/api/tune?max_saturation=2", json=body)
    assert bad.status_code == 422 and bad.json()["detail"][0]["field"] == "max_saturation"
    bad_q = client.post("/api/analyze", json={"controller": {"design": "lqr", "lqr": {"q": {"x": [1, -1, 1, 1]}}}})
    assert bad_q.status_code == 422 and bad_q.json()["detail"][0]["field"] == "controller.lqr.q.x[1]"
    path = tmp_path / "bad.json"
    path.write_text('{"controller": {"design": "lqr", "lqr": {"r": {"x": -1}}}}')
    r = subprocess.run([sys.executable, "-m", "app.cli", "tune", str(path)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "controller.lqr.r.x" in r.stderr and "[1e-06, 1e+06]" in r.stderr
    out = tmp_path / "tuned.json"
    r = subprocess.run([sys.executable, "-m", "app.cli", "tune", str(SCENARIOS / "fig09_circle_v3.json"), "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "fastest safe pole_scale" in r.stdout and "flight  1:" in r.stderr
    assert Scenario.load(out).controller.pole_scale == pytest.approx(got["pole_scale"], rel=1e-3)


def test_a_search_starts_no_trial_that_would_end_past_its_time_limit(monkeypatch):
    """A search flies another trial only while one as long as the longest so far still ends within
    the limit: trials of 1 s each against a 2.5 s limit make two (a third would end at 3 s), and the
    answer comes within the limit. (It used to start the third at 2 s and answer at 3 s.)"""
    import quadcore.tune as tune
    from quadcore.tune import shortest_safe_change

    flown = [0]
    monkeypatch.setattr(tune, "_clock", lambda: float(flown[0]))  # each trial takes 1 s, its progress callback included

    def progress(_trial):
        flown[0] += 1

    r = fastest_safe(Scenario.load(BELOW), time_limit=2.5, progress=progress)
    assert len(r.trials) == 2 and r.elapsed == 2.0 <= 2.5 and not r.converged
    flown[0] = 0
    sc = Scenario.from_dict({"n_drones": 6, "duration": 10.0, "start": {"kind": "reference"},
                             "formation_changes": [{"at": 2.0, "duration": 3.0, "formation": {"shape": "line", "spacing": 1.0}}]})  # fmt: skip
    c = shortest_safe_change(sc, 0, time_limit=2.5, progress=progress)
    assert len(c.trials) == 2 and c.elapsed == 2.0
    flown[0] = 0
    one = fastest_safe(Scenario.load(BELOW), time_limit=0.5, progress=progress)  # no room even for one: the first is flown
    assert len(one.trials) == 1 and one.elapsed == 1.0
