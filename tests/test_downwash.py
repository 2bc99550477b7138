"""Close formations: the downwash model's laws, its neighbour search against all pairs, stacked
drones against the z chain's closed form, ground effect against Cheeseman and Bennett's, and
the safety ellipsoid against a brute-force check."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

from quadcore import Scenario, downwash, run
from quadcore.controller import ControllerConfig
from quadcore.engine import wake
from quadcore.errors import InputError
from quadcore.flight import prepare
from quadcore.layout import LANES, N_STATE, N_WORK, P_K, W_GE, W_W, X, Y, Z, pack_params
from quadcore.metrics import Limits, flight_metrics
from quadcore.params import QuadParams
from quadcore.simulate import PreparedFlight, fly, simulate
from quadcore.tracks import TrackTerms

SIM = sys.modules["quadcore.simulate"]
DRAG = (0.25, 0.25, 0.25)
R = 0.1
RHO = 1.225


def _hold(points, *, model="nonlinear", dw=True, ge=False, integral=False, duration=20.0, params=None):
    """Drones holding the points (m) from rest there (the thesis's controller)."""
    n = len(points)
    p = params or QuadParams(drag=DRAG)
    terms = TrackTerms.zeros(n, [0.3])
    s0 = np.zeros((n, 12))
    for j, (x, y, z) in enumerate(points):
        terms.poly[j, 0, 0], terms.poly[j, 1, 0], terms.poly[j, 2, 0] = x, y, z
        s0[j, 0], s0[j, 2], s0[j, 4] = x, y, z
    return PreparedFlight(model=model, params=p, design=ControllerConfig(integral=integral).designed(), terms=terms, lag=np.zeros(n),
                          start_states=s0, duration=duration, sample_rate=100.0, downwash=dw, ground_effect=ge)  # fmt: skip


# --- the model ---------------------------------------------------------------------------------
def test_the_wake_starts_at_momentum_theorys_speed_and_keeps_the_laws_of_a_round_jet():
    T = 4.59
    vi = downwash.induced_speed(T, R, RHO)
    assert T == pytest.approx(2.0 * RHO * downwash.disk_area(R) * vi**2, rel=1e-12)  # momentum theory: T = 2ρAv²
    bd = downwash.B_DECAY * downwash.jet_diameter(R)
    tiny = 1e-9
    assert downwash.wake_speed(np.array(tiny), np.array(0.0), T, R, RHO) == pytest.approx(2.0 * vi, rel=1e-8)  # the far wake's 2 v_i
    depths = np.array([0.2, 0.5, 1.0, 2.0, 4.0, 8.0])
    uc = downwash.wake_speed(depths, np.zeros_like(depths), T, R, RHO)
    np.testing.assert_allclose(uc * (depths + bd), 2.0 * vi * bd, rtol=1e-12)  # the centreline decays as 1/(Δz + B d)
    halves = [scipy.optimize.brentq(lambda r, z=z, u=u: downwash.wake_speed(np.array(z), np.array(r), T, R, RHO) - u / 2, 1e-9, 5.0)
              for z, u in zip(depths, uc, strict=True)]  # fmt: skip
    np.testing.assert_allclose(np.diff(halves) / np.diff(depths), downwash.S_SPREAD, rtol=1e-9)  # it spreads linearly
    inside = 1.0 - 2.0 ** (-2.0 * downwash.WIDTH**2)  # the share of the momentum flux inside the cut-off
    for z, u, h in zip(depths, uc, halves, strict=True):
        flux = scipy.integrate.quad(lambda r, z=z: downwash.wake_speed(np.array(z), np.array(r), T, R, RHO) ** 2 * 2 * math.pi * r,
                                    0.0, 3 * downwash.WIDTH * h, points=[downwash.WIDTH * h], limit=200)[0]  # fmt: skip
        assert flux == pytest.approx(math.pi * u**2 * h**2 / (2 * math.log(2)) * inside, rel=1e-7)
        at_rotors = math.pi * (2 * vi * bd * downwash.S_SPREAD) ** 2 / (2 * math.log(2)) * inside
        assert flux == pytest.approx(at_rotors, rel=1e-7)  # the same at every depth
    assert downwash.wake_speed(np.array(-0.1), np.array(0.0), T, R, RHO) == 0.0  # nothing above the drone
    assert downwash.wake_speed(np.array(downwash.DEPTH * bd * 1.01), np.array(0.0), T, R, RHO) == 0.0


def _formation(rng, n):
    pos = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(0, 12, n)])
    pos[: n // 3, :2] = np.round(pos[: n // 3, :2])  # some stacked in columns
    return pos


def test_the_neighbour_search_finds_every_wake_all_pairs_find():
    rng = np.random.default_rng(5)
    for n in (1, 2, 9, 140, 700):
        pos = _formation(rng, n)
        thrust = rng.uniform(2.0, 8.0, n)
        alive = (rng.uniform(size=n) > 0.1).astype(float)
        S, F = np.zeros((N_STATE, n)), np.zeros((N_STATE, n))
        S[X], S[Y], S[Z] = pos.T
        out = np.zeros((n, 3))
        wake.wakes(S, thrust, alive, R, RHO, n, np.arange(n), out, F, 0.0)
        ref = downwash.wakes_at(pos[alive > 0], thrust[alive > 0], R, RHO)
        np.testing.assert_allclose(out[alive > 0], ref, rtol=1e-12, atol=1e-12)
        assert np.any(out[:, 2] < 0) or n < 3
        # again from the order the last call left (the drones moved a little): the same
        pos2 = pos + rng.normal(0, 0.05, pos.shape)
        S[X], S[Y], S[Z] = pos2.T
        order = np.arange(n)
        wake.wakes(S, thrust, alive, R, RHO, n, order, out, F, 0.0)
        wake.wakes(S, thrust, alive, R, RHO, n, order, out, F, 0.0)
        np.testing.assert_allclose(out[alive > 0], downwash.wakes_at(pos2[alive > 0], thrust[alive > 0], R, RHO), rtol=1e-12, atol=1e-12)


def test_runs_of_a_flight_feel_only_their_own_wakes_and_the_lanes_sum_the_same():
    rng = np.random.default_rng(8)
    n1, runs = 12, 3
    pos = np.concatenate([_formation(rng, n1) for _ in range(runs)])
    thrust = rng.uniform(2.0, 8.0, n1 * runs)
    S, F = np.zeros((N_STATE, n1 * runs)), np.zeros((N_STATE, n1 * runs))
    S[X], S[Y], S[Z] = pos.T
    out = np.zeros((n1 * runs, 3))
    wake.wakes(S, thrust, np.ones(n1 * runs), R, RHO, n1, np.tile(np.arange(n1), runs), out, F, 0.0)
    lanes = np.zeros(N_STATE * LANES)
    wk = np.zeros(N_WORK * LANES)
    WAKE, FL = np.zeros(3 * LANES), np.zeros(N_STATE * LANES)
    P = pack_params(QuadParams(rotor_radius=R), air_density=RHO)
    for r in range(runs):
        rows = slice(r * n1, (r + 1) * n1)
        np.testing.assert_allclose(out[rows], downwash.wakes_at(pos[rows], thrust[rows], R, RHO), rtol=1e-12, atol=1e-12)
    w = n1 * runs
    for c, row in ((0, X), (1, Y), (2, Z)):
        lanes[row * LANES : row * LANES + w] = pos[:, c]
    for i in range(4):  # ω² giving each lane its thrust, no ground factor
        wk[(W_W + i) * LANES : (W_W + i) * LANES + w] = thrust / (4 * P[P_K])
    wk[W_GE * LANES : (W_GE + 1) * LANES] = 1.0
    wake.lane_wakes(w, n1, np.ones(LANES, dtype=np.bool_), lanes, P, wk, WAKE, FL)
    np.testing.assert_allclose(WAKE[2 * LANES : 2 * LANES + w], out[:, 2], rtol=1e-12, atol=1e-12)


# --- stacked drones ------------------------------------------------------------------------------
def _sag(gap, side=0.0, model="nonlinear"):
    r = simulate(_hold([(0, 0, 3.0 + gap), (side, 0, 3.0)], model=model))
    assert r.status == "ok"
    return r, r.positions[-1, 1, 2] - 3.0


def test_the_upper_drone_flies_as_if_alone_and_the_lower_one_sinks_less_the_higher_the_gap():
    alone = simulate(_hold([(0, 0, 3.4)]))
    pair, sag = _sag(0.4)
    assert np.max(np.abs(pair.positions[:, 0] - alone.positions[:, 0])) <= 1e-9
    assert sag < -0.05 and pair.wake_speeds[-1, 1] > 1.0 and np.all(pair.wake_speeds[:, 0] == 0.0)
    sags = [_sag(g)[1] for g in (0.3, 0.6, 1.2)]
    assert sags[0] < sags[1] < sags[2] < 0.0
    side, sag_side = _sag(0.4, side=2.0)
    assert abs(sag_side) <= 1e-9 and np.all(side.wake_speeds == 0.0)


@pytest.mark.parametrize("model", ["nonlinear", "linear"])
def test_the_sag_is_the_drag_of_the_wake_through_the_z_chains_static_gain(model):
    """z chain at rest in a downward air speed U with drag D: z − z_r = −D U / (m k₉) (as in a
    steady wind, test_wind); U the model's wake speed at the gap the drones really have (the
    nonlinear model: gap − sag, solved for; the linear model: at the references)."""
    p = QuadParams(drag=DRAG)
    k9 = ControllerConfig().designed().gain_vector[8]
    hover = p.m * p.g
    for gap in (0.3, 0.6, 1.2):
        r, sag = _sag(gap, model=model)

        def u(g):
            return float(downwash.wake_speed(np.array(g), np.array(0.0), hover, p.rotor_radius, RHO))

        if model == "linear":
            predicted = -p.drag[2] * u(gap) / (p.m * k9)
            assert sag == pytest.approx(predicted, rel=1e-6)
        else:
            predicted = scipy.optimize.brentq(lambda s, gap=gap: s + p.drag[2] * u(gap - s) / (p.m * k9), -2.0, 0.0)
            assert sag == pytest.approx(predicted, rel=0.1)
            assert r.wake_speeds[-1, 1] == pytest.approx(u(gap - sag), rel=0.02)  # its thrust is its weight's


def test_a_run_too_large_for_a_block_steps_together_outside_the_loop_and_flies_the_same(monkeypatch):
    f = _hold([(0.3 * j, 0, 3.0 + 0.5 * (j % 3)) for j in range(9)], duration=6.0)
    inside = simulate(f)
    monkeypatch.setattr(SIM, "IN_LOOP", 0)
    outside = simulate(f)
    assert inside.wake_speeds.max() > 1.0
    np.testing.assert_allclose(outside.positions, inside.positions, atol=1e-9, rtol=0)
    np.testing.assert_allclose(outside.wake_speeds, inside.wake_speeds, atol=1e-9, rtol=0)


def test_a_stepwise_flight_with_rotor_lag_and_an_estimator_keeps_every_state_row_between_its_steps(monkeypatch):
    """Between the calls of a stepped flight only the integrated state rows are kept (here two
    ranges: the body and the rotors with the estimate, ``Variant.segments``): it flies exactly as
    the loop flies the same run in one call."""
    offsets = [[0.3 * (j % 3), 0.0, 0.6 * (j // 3)] for j in range(9)]
    sc = Scenario.from_dict({"n_drones": 9, "model": "nonlinear", "formation": {"shape": "custom", "offsets": offsets},
                             "track": {"kind": "circle", "radius": 3, "angular_speed": 0.3, "height": 3}, "start": {"kind": "reference"},
                             "params": {"drag": list(DRAG), "rotor_time_constant": 0.03}, "environment": {"downwash": True},
                             "sensing": {"estimator": {"kind": "kalman"}, "outputs": "position", "rate": 50,
                                         "noise": {"position": 0.02, "angles": 0.01}},
                             "duration": 6, "sample_rate": 100})  # fmt: skip
    f = prepare(sc)
    assert len(f.variant.segments) == 2
    inside = simulate(f)
    monkeypatch.setattr(SIM, "IN_LOOP", 0)
    outside = simulate(f)
    assert inside.wake_speeds.max() > 1.0
    np.testing.assert_array_equal(outside.positions, inside.positions)
    np.testing.assert_array_equal(outside.wake_speeds, inside.wake_speeds)


def test_a_stepwise_flight_split_over_threads_is_bit_for_bit_the_one_thread_flight(monkeypatch):
    """Each thread sorts every drone of the run for itself and sums the wakes at its own: the
    threads' halves of a run (here of columns of stacked drones) fly exactly as one thread flies
    them all."""
    import threading

    monkeypatch.setattr(SIM, "IN_LOOP", 0)
    monkeypatch.setattr(SIM, "PARALLEL", True)
    monkeypatch.setitem(SIM.PARALLEL_MIN_WORK, "nonlinear", 0)
    f = _hold([(0.25 * (j % 4), 0.1 * (j // 8), 3.0 + 0.6 * (j // 4)) for j in range(12)], duration=6.0)
    threads: set[str] = set()
    loop = SIM.nonlinear.fly

    def spy(*args):
        threads.add(threading.current_thread().name)
        return loop(*args)

    monkeypatch.setattr(SIM.nonlinear, "fly", spy)
    split = simulate(f)
    assert len(threads) == min(SIM.THREADS, 2)  # (the calling thread and one of the pool's, each its half in one call)
    threads.clear()
    with SIM.flights_in_this_thread():
        alone = simulate(f)
    assert len(threads) == 1
    assert split.wake_speeds.max() > 1.0
    np.testing.assert_array_equal(split.positions, alone.positions)
    np.testing.assert_array_equal(split.wake_speeds, alone.wake_speeds)


def test_stepwise_flights_from_many_threads_at_once_share_the_pool_and_each_flies_as_alone(monkeypatch):
    """Six stepwise flights at once from four threads (the API's): each sends one chunk to the
    flights' pool and flies the other itself, the two meeting at their own barrier after each step;
    a chunk waiting for a free thread of the pool holds up its own flight only."""
    from concurrent.futures import ThreadPoolExecutor

    monkeypatch.setattr(SIM, "IN_LOOP", 0)
    monkeypatch.setattr(SIM, "PARALLEL", True)
    monkeypatch.setitem(SIM.PARALLEL_MIN_WORK, "nonlinear", 0)
    f = _hold([(0.25 * (j % 4), 0.1 * (j // 8), 3.0 + 0.6 * (j // 4)) for j in range(12)], duration=3.0)
    with SIM.flights_in_this_thread():
        alone = simulate(f)
    with ThreadPoolExecutor(4) as callers:
        flights = [callers.submit(simulate, f) for _ in range(6)]
        for flight in flights:
            r = flight.result(timeout=120)
            np.testing.assert_array_equal(r.positions, alone.positions)
            np.testing.assert_array_equal(r.wake_speeds, alone.wake_speeds)


@pytest.mark.parametrize("in_loop", [True, False])
def test_each_run_of_a_coupled_flight_is_its_flight_alone(monkeypatch, in_loop):
    if not in_loop:
        monkeypatch.setattr(SIM, "IN_LOOP", 0)
    f = _hold([(0, 0, 3.4), (0.05, 0, 3.0), (1.0, 0, 3.2)], duration=4.0)
    one = simulate(f)
    both = fly(f, runs=3)
    for r in both:
        np.testing.assert_allclose(r.positions, one.positions, atol=1e-12, rtol=0)
        np.testing.assert_allclose(r.wake_speeds, one.wake_speeds, atol=1e-12, rtol=0)


def test_downwash_off_or_absent_is_todays_flight_and_the_file_keeps_its_form():
    sc = Scenario.from_dict({"n_drones": 5, "duration": 4.0, "formation": {"shape": "heights"}})
    off = Scenario.from_dict({**sc.to_dict(), "environment": {"downwash": False, "ground_effect": False, "air_density": 1.225}})
    assert "environment" not in off.to_dict() and off == sc
    a, b = run(sc).result, run(off).result
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.wake_speeds is None
    on = Scenario.from_dict({**sc.to_dict(), "environment": {"downwash": True}})
    assert on.to_dict()["environment"] == {"wind": [0.0, 0.0, 0.0], "turbulence": None, "downwash": True}
    with pytest.raises(InputError) as exc:
        Scenario.from_dict({"environment": {"air_density": 3.0}})
    assert exc.value.field == "environment.air_density" and "1.5" in str(exc.value)


def test_a_stacked_formation_without_drag_is_told_that_downwash_does_nothing():
    sc = Scenario.from_dict({"n_drones": 3, "duration": 3.0, "formation": {"shape": "heights"}, "environment": {"downwash": True}})
    codes = [w.code for w in run(sc).metrics.warnings]
    assert "still_air" in codes


# --- ground effect -------------------------------------------------------------------------------
def test_a_drone_near_the_ground_settles_where_the_grounds_extra_thrust_carries_its_weight():
    """Thrust m(g + v)/(1 − (R/4z)²) = m g with v = k₀(z_r − z) at rest: (z − z_r) k₀ = g (R/4z)²."""
    p = QuadParams(rotor_radius=R)
    k0 = ControllerConfig().designed().gain_vector[8]
    for zr in (0.2, 0.5, 3.0):
        r = simulate(_hold([(0, 0, zr)], dw=False, ge=True, duration=30.0, params=p))
        z = scipy.optimize.brentq(lambda z, zr=zr: (z - zr) * k0 - p.g * (R / (4 * z)) ** 2, zr, zr + 1.0)
        assert r.positions[-1, 0, 2] == pytest.approx(z, rel=0.05)
        assert r.positions[-1, 0, 2] - zr == pytest.approx(z - zr, rel=1e-3)  # (the offset itself, to 0.1 %)
    lifted = simulate(_hold([(0, 0, 0.2)], dw=False, ge=True, integral=True, duration=30.0, params=p))
    assert abs(lifted.positions[-1, 0, 2] - 0.2) < 1e-3  # integral action removes the offset


def test_the_grounds_factor_is_cheeseman_and_bennetts_capped_at_half_a_rotor_radius():
    from quadcore.engine.physics import ground_effect

    P = pack_params(QuadParams(rotor_radius=R))
    S, WK = np.zeros(N_STATE * LANES), np.zeros(N_WORK * LANES)
    z = np.array([0.0, 0.01, 0.05, 0.06, 0.2, 1.0, 10.0])
    S[Z * LANES : Z * LANES + z.size] = z
    ground_effect(np.int64(z.size), S, P, WK)
    expected = 1.0 / (1.0 - (R / (4.0 * np.maximum(z, R / 2))) ** 2)
    np.testing.assert_allclose(WK[W_GE * LANES : W_GE * LANES + z.size], expected, rtol=1e-15)
    assert expected[0] == pytest.approx(4.0 / 3.0) and expected[-1] == pytest.approx(1.0, abs=1e-4)


# --- the safety ellipsoid -------------------------------------------------------------------------
def test_the_safety_ellipsoid_flags_a_stacked_pair_the_sphere_passes_and_says_who_was_above():
    stacked = Scenario.from_dict({"n_drones": 2, "duration": 3.0, "formation": {"shape": "custom", "offsets": [[0, 0, 0.6], [0, 0, 0]]},
                                  "limits": {"safety_distance": 0.5, "safety_ellipsoid": [0.3, 0.3, 0.8]}})  # fmt: skip
    f = run(stacked)
    codes = {w.code: w for w in f.metrics.warnings}
    assert "separation" in codes and f.metrics.min_clearance == pytest.approx(0.6 / 0.8, rel=1e-3)
    msg = codes["separation"].message
    assert "#0 0.60 m above #1" in msg and "[0.3, 0.3, 0.8]" in msg
    side = Scenario.from_dict({**stacked.to_dict(), "formation": {"shape": "custom", "offsets": [[0.6, 0, 0], [0, 0, 0]]}})
    assert "separation" not in {w.code for w in run(side).metrics.warnings}  # 0.6 m to the side: outside a 0.3 m radius
    sphere = Scenario.from_dict({**stacked.to_dict(), "limits": {"safety_distance": 0.5}})
    assert "separation" not in {w.code for w in run(sphere).metrics.warnings}
    assert run(sphere).metrics.min_clearance is None


def test_the_ellipsoid_check_over_a_flight_is_the_brute_force_one():
    rng = np.random.default_rng(2)
    sc = Scenario.from_dict({"n_drones": 9, "duration": 6.0, "formation": {"shape": "heights", "spacing": 0.4, "height_step": 0.2},
                             "start": {"kind": "ground", "spacing": 0.4}})  # fmt: skip
    result = run(sc).result
    for radii in ((0.3, 0.3, 0.8), tuple(rng.uniform(0.1, 1.0, 3))):
        lim = Limits(safety_ellipsoid=radii)
        m = flight_metrics(result, lim)
        d = (result.positions[:, :, None] - result.positions[:, None]) / np.array(radii)
        e = np.linalg.norm(d, axis=3) + np.eye(9) * 1e9
        assert m.min_clearance == pytest.approx(e.min(), rel=1e-12)
        k, i, j = np.unravel_index(np.argmin(e), e.shape)
        assert set(m.clearance_pair) == {i, j} and m.clearance_time == pytest.approx(result.t[k])
        assert set(m.too_close) == set(np.flatnonzero((e < 1.0).any(axis=(0, 2))))


def test_the_ellipsoid_is_refused_out_of_range_by_name():
    for bad, where in (([0.3, 0.3], "limits.safety_ellipsoid"), ([0.3, 0.0, 0.8], "limits.safety_ellipsoid[1]"),
                       ([0.3, 0.3, 200], "limits.safety_ellipsoid[2]")):  # fmt: skip
        with pytest.raises(InputError) as exc:
            Scenario.from_dict({"limits": {"safety_ellipsoid": bad}})
        assert exc.value.field == where
    assert "safety_ellipsoid" not in Scenario().to_dict()["limits"]
