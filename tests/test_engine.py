"""The flight engine (``quadcore.engine``): one loop per model over blocks of drones.

- Lanes are independent: every option's flight of several drones in a block equals each drone
  flown alone, bit for bit (refined saturated steps, divergence, an estimator's measurements,
  plans, wind, rotor lag included).
- The references the loop flies are the terms' and the plan's own (numpy, ``tracks.evaluate``).
- Rotor lag, the first new term: τ → 0 gives today's flight (to first order in τ); a hover step
  agrees with ``solve_ivp`` of the same equations written independently (``thesis_model``); the
  flown poles with the lag are the eigenvalues of a finite-difference linearisation.
- The options are data: one Variant per flight, one compiled loop per model.
"""

from __future__ import annotations

import dataclasses
import math

import numba as nb
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import thesis_model as tm
from quadcore import QuadParams, Scenario
from quadcore.compile import ITEMS
from quadcore.controller import ControllerConfig
from quadcore.engine import wake
from quadcore.engine.lanes import sincos
from quadcore.engine.leaves import BARRIER_WAIT, Barrier, Leaf
from quadcore.flight import prepare, run
from quadcore.plan import planned_references
from quadcore.robustness import flown_eigenvalues
from quadcore.simulate import PreparedFlight, fly, simulate
from quadcore.variant import LOOPS, OPTIONS, Variant

KALMAN = {"estimator": {"kind": "kalman"}, "noise": {"position": 0.02, "angles": 0.01}, "seed": 3}
WINDY = {"params": {"drag": [0.25, 0.25, 0.25]}, "environment": {"wind": [4.0, 1.0, 0.0], "turbulence": {"seed": 1}}}
FAST = {"x": [-6, -6.5, -7, -7.5], "y": [-6, -6.5, -7, -7.5], "z": [-6, -7], "yaw": [-3, -3]}
FIELDS = ("positions", "attitudes", "references", "states", "rotor_speeds", "estimates", "max_tilt", "max_tilt_time",
          "max_rotor_speed", "saturated_fraction", "t")  # fmt: skip
CASES = {
    "still air": {},
    "saturating rotors": {"controller": {"poles": FAST}, "start": {"kind": "ground"}},
    "a divergence": {"controller": {"poles": {"x": [-30, -32, -34, -36], "y": [-30, -32, -34, -36]}}, "start": {"kind": "ground"}},
    "integral action": {"controller": {"integral": True}, "start": {"kind": "ground"}},
    "flat feedforward": {"controller": {"feedforward": "flat"}},
    "a plan": {"takeoff": {"duration": 2.0}, "start": {"kind": "below"},
               "formation_changes": [{"at": 3.0, "duration": 2.0, "formation": {"shape": "line", "spacing": 1.2}}]},
    "wind and drag": WINDY,
    "a Kalman filter": {"sensing": KALMAN},
    "an observer at 25 Hz": {"sensing": {**KALMAN, "rate": 25.0, "estimator": {"kind": "observer"}}},
    "rotor lag": {"params": {"rotor_time_constant": 0.03}, "start": {"kind": "ground"}},
    "ground effect": {"environment": {"ground_effect": True}, "start": {"kind": "ground"}, "takeoff": {"duration": 3.0}},
}


def _flights_together_and_alone(data: dict, model: str):
    sc = Scenario.from_dict({"n_drones": 5, "duration": 6.0, "model": model, **data})
    f = prepare(sc)
    est = f.estimator
    wind = None if f.airflow is None else f.airflow.sample(0)
    noise = None
    if est is not None:
        from quadcore.sensing import measurement_noise

        noise = measurement_noise(est, (sc.n_samples - 1) // est.every, sc.n_drones, 3)
    together = fly(f, wind=wind, noise=noise, record_states=True, record_rotors=True)[0]
    alone = []
    for j in range(sc.n_drones):
        rows = np.arange(j, f.terms.poly.shape[0], sc.n_drones)  # drone j of every phase
        t = f.terms
        one = dataclasses.replace(f, terms=type(t)(t.poly[rows], t.cos_amp[rows], t.sin_amp[rows], t.freqs), lag=f.lag[rows],
                                  start_states=f.start_states[j : j + 1])  # fmt: skip
        alone.append(fly(one, wind=None if wind is None else wind[:, j : j + 1], noise=None if noise is None else noise[:, j : j + 1],
                         record_states=True, record_rotors=True)[0])  # fmt: skip
    return together, alone


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("model", LOOPS)
def test_each_drone_of_a_block_flies_as_it_would_alone(case, model):
    if model == "linear" and case in ("flat feedforward", "rotor lag", "a divergence", "ground effect"):
        pytest.skip("a nonlinear option")
    together, alone = _flights_together_and_alone(CASES[case], model)
    if case == "saturating rotors" and model == "nonlinear":
        assert together.saturated_fraction.max() > 0  # the refined steps were taken
    if case == "a divergence":
        assert together.status == "diverged"
    for j, one in enumerate(alone):
        n = min(one.positions.shape[0], together.positions.shape[0])  # a flight's data end at its first divergence
        for name in ("positions", "attitudes", "references", "states", "rotor_speeds"):
            np.testing.assert_array_equal(getattr(together, name)[:n, j], getattr(one, name)[:n, 0], err_msg=f"{name} of #{j}")
        if together.estimates is not None:
            np.testing.assert_array_equal(together.estimates[:n, j], one.estimates[:n, 0])
        if together.status == "ok":
            assert together.max_tilt[j] == one.max_tilt[0] and together.saturated_fraction[j] == one.saturated_fraction[0]


@pytest.mark.parametrize("model", LOOPS)
def test_the_loop_flies_the_references_of_the_terms_and_the_plan(model):
    """The references recorded by the loop (its own evaluation: angle differences of a block's
    harmonics, the blend in compiled code) against numpy's evaluation of the same terms."""
    sc = Scenario.from_dict({"n_drones": 7, "duration": 12.0, "model": model, "takeoff": {"duration": 2.0}, "start": {"kind": "below"},
                             "track": {"kind": "viviani", "radius": 4, "angular_speed": 0.3, "height": 6},
                             "formation_changes": [{"at": 4.0, "duration": 3.0, "formation": {"shape": "line", "spacing": 0.8}}],
                             "landing": {"at": 8.0, "duration": 3.0}})  # fmt: skip
    f = prepare(sc)
    r = simulate(f)
    want = planned_references(f.terms, f.lag, f.schedule, r.t)[:, :, :3, 0]
    np.testing.assert_allclose(r.references, want, rtol=0, atol=1e-12)


def test_the_lanes_sines_and_cosines_are_libms_within_two_ulp():
    rng = np.random.default_rng(7)
    for bound in (1.6, 7.0, 1e2, 1e4):  # attitudes, and arguments far from zero
        x = np.concatenate([rng.uniform(-bound, bound, 20_000), [0.0, -0.0, math.pi / 4, -math.pi / 2, 5e-324]])
        got = np.array([sincos.py_func(v) for v in x])
        want = np.array([(math.sin(v), math.cos(v)) for v in x])
        # 2 ulp; near a zero of sin or cos (cos(−π/2) = 6e-17) the reduction's error, 1e-31 absolute, decides
        assert np.all(np.abs(got - want) <= np.maximum(2 * np.spacing(np.abs(want)), 1e-30)), bound


# --- rotor lag ----------------------------------------------------------------------------


def _lagged(sc: Scenario, tau: float | None) -> Scenario:
    return sc.with_(params=dataclasses.replace(sc.params, rotor_time_constant=tau))


def test_rotor_lag_tends_to_todays_flight_as_tau_goes_to_zero():
    """ω̇ = (ω_cmd − ω)/τ: the flight's distance from the instantaneous rotors' halves with τ (first order)."""
    sc = Scenario.from_dict({"n_drones": 3, "duration": 8.0, "start": {"kind": "ground"}, "model": "nonlinear"})
    today = run(sc).result
    gaps = []
    for tau in (0.04, 0.02, 0.01):
        f = run(_lagged(sc, tau)).result
        assert f.status == "ok"
        gaps.append(float(np.abs(f.positions - today.positions).max()))
    assert gaps[0] > gaps[1] > gaps[2] > 0
    for a, b in zip(gaps, gaps[1:], strict=False):
        assert a / b == pytest.approx(2.0, rel=0.15)  # first order in τ
    assert gaps[-1] < 0.05


def test_a_hover_step_with_rotor_lag_agrees_with_solve_ivp_of_the_same_equations():
    """One drone 0.5 m below and 0.3 m beside its hover reference, τ = 0.05 s: the engine's flight
    against DOP853 of the thesis's equations (``thesis_model``) with four rotor states,
    ω̇ = (√clip(ω²_cmd) − ω)/τ, thrust and torques from ω², the rotors starting at their first command."""
    tau = 0.05
    p = QuadParams(rotor_time_constant=tau)
    sc = Scenario.from_dict({"n_drones": 1, "duration": 4.0, "sample_rate": 50.0, "model": "nonlinear", "params": {"rotor_time_constant": tau},
                             "track": {"kind": "line", "speed": 1e-12, "height": 2.0},
                             "start": {"kind": "positions", "positions": [[0.3, 0.0, 1.5]]}})  # fmt: skip
    f = prepare(sc)
    res = simulate(f, record_states=True, record_rotors=True)
    ctl = sc.controller.designed()
    ref0 = planned_references(f.terms, f.lag, f.schedule, np.zeros(1))[0, 0]

    def command(t, s):
        ref = planned_references(f.terms, f.lag, f.schedule, np.array([t]))[0, 0]
        u = tm.control(tm.errors(s, ref, p.g), ref, ctl, p)
        return np.sqrt(np.clip(tm.rotor_squares(u, p), 0.0, p.omega_limit**2))

    def rhs(t, y):
        s, w = y[:12], y[12:]
        return np.concatenate([tm.newton_euler(s, w * w, p), (command(t, s) - w) / tau])

    s0 = f.start_states[0]
    assert np.abs(ref0[:3, 0] - [0.0, 0.0, 2.0]).max() < 1e-9
    sol = solve_ivp(rhs, (0.0, sc.duration), np.concatenate([s0, command(0.0, s0)]), t_eval=res.t, rtol=1e-10, atol=1e-10, method="DOP853")
    assert sol.success
    np.testing.assert_allclose(res.states[:, 0], sol.y[:12].T, atol=2e-6)
    np.testing.assert_allclose(res.rotor_speeds[:, 0], sol.y[12:].T, rtol=1e-6)
    assert res.positions[-1, 0, 2] == pytest.approx(2.0, abs=5e-3)  # it is settling


@pytest.mark.parametrize("integral", [False, True])
def test_the_flown_poles_with_rotor_lag_are_the_eigenvalues_of_the_linearised_closed_loop(integral):
    """At hover each chain's input lags by 1/(τ s + 1): its poles are the roots of (τ s + 1) sⁿ +
    kₙ sⁿ⁻¹ + … + k₁ (``robustness.flown_eigenvalues``); the 16 (20) eigenvalues of a central-difference
    Jacobian of the thesis's closed loop with four rotor states (and four integrals) are the same."""
    tau = 0.08
    p = QuadParams(rotor_time_constant=tau)
    ctl = ControllerConfig(integral=integral).designed()
    ref = np.zeros((4, 5))
    ref[2, 0] = 3.0
    w_h = p.omega_hover

    def rhs(y):
        s, w = y[:12], y[12:16]
        e = tm.errors(s, ref, p.g)
        u = tm.control(e, ref, ctl, p, y[16:] if integral else None)
        dy = [tm.newton_euler(s, w * w, p), (np.sqrt(np.clip(tm.rotor_squares(u, p), 0.0, None)) - w) / tau]
        if integral:
            dy.append(e[[0, 4, 8, 10]])
        return np.concatenate(dy)

    y0 = np.zeros(20 if integral else 16)
    y0[4], y0[12:16] = 3.0, w_h
    assert np.abs(rhs(y0)).max() < 1e-8  # hover is the equilibrium
    J = np.empty((y0.size, y0.size))
    for i in range(y0.size):
        d = np.zeros(y0.size)
        d[i] = 1e-6 * max(1.0, abs(y0[i]))
        J[:, i] = (rhs(y0 + d) - rhs(y0 - d)) / (2 * d[i])
    want = np.linalg.eigvals(J)
    got = flown_eigenvalues(ctl, p, None)
    assert got.shape == want.shape
    _same_roots(got, want, 1e-5)
    for k in ctl.gains.values():  # and the closed form: (τ s + 1) sⁿ + kₙ sⁿ⁻¹ + … + k₁
        poly = np.polyadd(np.polymul([tau, 1.0], np.r_[1.0, np.zeros(len(k))]), k[::-1])
        _same_roots(np.roots(poly), got, 1e-6, subset=True)


@pytest.mark.parametrize("integral", [False, True])
def test_the_flown_settling_times_with_rotor_lag_are_those_of_the_lagged_chain_integrated(integral):
    """Each chain with the lag, integrated by ``solve_ivp`` from its equations (eₖ' = eₖ₊₁, eₙ' = ν,
    τ ν' = −Σ kᵢ eᵢ − ν; with integral action the integral first) from a unit position (or yaw)
    error, leaves the 2 % band for the last time when ``flown_settling_times`` says (to its samples)."""
    from scipy.integrate import solve_ivp

    from quadcore.robustness import flown_settling_times

    tau = 0.08
    ctl = ControllerConfig(integral=integral).designed()
    got = flown_settling_times(ctl, QuadParams(rotor_time_constant=tau), None)
    for name, k in ctl.gains.items():
        n = len(k)

        def rhs(_t, y, k=k, n=n):
            e, nu = y[:n], y[n]
            return np.r_[e[1:], nu, (-k @ e - nu) / tau]

        y0 = np.zeros(n + 1)
        y0[1 if integral else 0] = 1.0
        ts = np.arange(0.0, 40.0, 1e-3)
        e1 = solve_ivp(rhs, (0.0, ts[-1]), y0, t_eval=ts, rtol=1e-10, atol=1e-12, method="DOP853").y[1 if integral else 0]
        want = ts[np.flatnonzero(np.abs(e1) > 0.02)[-1]]
        assert 0.5 < want < 30.0 and abs(got[name] - want) < 0.01, (name, got[name], want)  # (its samples: ~4 ms apart here)
    assert flown_settling_times(ctl, QuadParams(), None) == pytest.approx(ctl.settling_times(), abs=1e-12)  # no lag: the design's


def _same_roots(a: np.ndarray, b: np.ndarray, tol: float, subset: bool = False) -> None:
    """Each of ``a`` matched to a distinct nearest of ``b`` within ``tol`` (all of b too, unless a subset)."""
    left = list(b)
    for r in a:
        i = int(np.argmin([abs(r - x) for x in left]))
        assert abs(r - left[i]) < tol * max(1.0, abs(r)), (r, left[i])
        left.pop(i)
    assert subset or not left


def test_rotor_lag_reaches_the_catalog_and_is_refused_out_of_range():
    from quadcore import InputError
    from quadcore.scenario import field_catalog

    entry = field_catalog()["params.rotor_time_constant"]
    assert entry["unit"] == "s" and entry["default"] is None
    with pytest.raises(InputError, match="params.rotor_time_constant"):
        Scenario.from_dict({"params": {"rotor_time_constant": 0.0}})


# --- options as data ----------------------------------------------------------------------


def test_one_variant_per_flight_names_every_option_it_has():
    sc = Scenario.from_dict({"model": "nonlinear", "controller": {"integral": True, "feedforward": "flat"}, "takeoff": {"duration": 1.0},
                             "params": {"rotor_time_constant": 0.02, "drag": [0.1, 0.1, 0.1]}, "sensing": KALMAN})  # fmt: skip
    v = prepare(sc).variant
    assert v.options == {"plan", "integral", "flat", "estimator", "drag", "rotor_lag"}
    assert v.loop == "nonlinear" and v.segments == ((0, 32),)
    assert prepare(Scenario.from_dict({"sensing": KALMAN})).variant.segments == ((0, 12), (20, 32))
    assert v.words() == "take-off, formation changes or landing, integral action, flat feedforward, a state estimator, drag and rotor lag"
    assert prepare(Scenario()).variant == Variant("nonlinear")
    assert prepare(sc.with_(model="linear")).variant.options == {"plan", "integral", "estimator", "drag"}  # flat and lag: nonlinear only
    assert len({o.flag for o in OPTIONS.values()}) == len(OPTIONS)


def test_the_product_compiles_one_loop_per_model_and_the_measures():
    names = [name for name, _ in ITEMS]
    assert names == ["nonlinear loop", "flight measures", "linear loop", "wakes", "big flights' closest pair"]
    assert len([name for name in names if name.endswith(" loop")]) <= 4


def test_a_prepared_flight_flies_again_with_other_gains_keeping_its_terms():
    f = prepare(Scenario.from_dict({"n_drones": 4, "duration": 3.0, "takeoff": {"duration": 1.0}}))
    g = f.with_design(ControllerConfig(pole_scale=1.5).designed())
    assert g.lane_terms is f.lane_terms and np.shares_memory(g.start_states, f.start_states)
    assert isinstance(g, PreparedFlight) and g.design.fastest_rate == pytest.approx(1.5 * f.design.fastest_rate)
    a = simulate(g).positions
    b = simulate(prepare(Scenario.from_dict({"n_drones": 4, "duration": 3.0, "takeoff": {"duration": 1.0},
                                            "controller": {"pole_scale": 1.5}}))).positions  # fmt: skip
    np.testing.assert_array_equal(a, b)


def test_the_loops_call_their_large_leaves_by_address_and_each_loop_compiles_once():
    """The large leaves are handed to the loops as first-class functions (a call by name would link
    a copy into the loop's machine code, compiled again): no loop names one, each loop was compiled
    for the leaves' function types, and flights with options reuse each loop's one version."""
    import dis

    from quadcore.engine import law, linear, nonlinear

    flat = {"controller": {"feedforward": "flat"}}
    for sc in (Scenario.from_dict({"n_drones": 3, "duration": 1.0, "model": m, **extra})
               for m in ("nonlinear", "linear") for extra in ({}, {"sensing": KALMAN}, WINDY, flat)):  # fmt: skip
        simulate(prepare(sc))
    compiled = [leaf for leaf in nonlinear.LEAVES if isinstance(leaf, Leaf)]  # (the C library's barrier is not compiled)
    compiled += [law.FLAT_ERRORS, nonlinear.MEASURE]  # (the flat and the Kalman flights' in place of LEAVES' stand-ins)
    names = {leaf.dispatcher.__name__ for leaf in compiled} | {wake.RECEIVE.dispatcher.__name__, wake.LANE_WAKES.dispatcher.__name__}
    for fn in (nonlinear.fly, nonlinear.rk_step, linear.fly):
        assert not names & {i.argval for i in dis.get_instructions(fn.py_func) if i.opname == "LOAD_GLOBAL"}, fn
    assert nonlinear.fly.signatures == [nonlinear.fly.signatures[0][:-1] + (nb.typeof(nonlinear.LEAVES),)]
    assert linear.fly.signatures == [linear.fly.signatures[0][:-1] + (nonlinear.REFERENCES.type,)]
    assert all(isinstance(t, nb.types.FunctionType) for t in nb.typeof(nonlinear.LEAVES))
    # each compiled once, as a C callback at an address (numba's cfunc): its dispatcher never compiles
    assert all(leaf.address > 0 and leaf.compiled_here is not None and leaf.dispatcher.signatures == [] for leaf in compiled)


@nb.njit(nogil=True)
def _count_at_a_barrier(wait, address, me, steps, counters, seen):
    """Thread ``me`` (0 or 1) writes its step into ``counters[me]``, waits at the barrier, then reads
    the other's: thread 0 does far more work a step, so without the barrier thread 1 runs ahead."""
    x = 0.0
    for s in range(steps):
        for k in range(200000 if me == 0 else 1):
            x += math.sqrt(k + s)
        counters[me] = s
        if address != 0:
            wait(address)
        seen[me, s] = counters[1 - me]
    counters[2 + me] = x


@pytest.mark.skipif(BARRIER_WAIT is None, reason="this C library has no POSIX barriers")
def test_threads_meet_at_the_barrier_inside_compiled_code_and_drift_apart_without_it():
    """Each thread, past the barrier after its step s, sees the other at step s or s + 1 (it may
    have gone on to write its next step), never behind: the loop's threads of a stepwise flight
    read every drone's sources only after all of them wrote theirs."""
    import threading

    steps = 300
    for use in (True, False):
        counters, seen = np.full(4, -1.0), np.zeros((2, steps))
        with Barrier(2) as barrier:
            address = barrier.address if use else 0
            other = threading.Thread(target=_count_at_a_barrier, args=(BARRIER_WAIT, address, 1, steps, counters, seen))
            other.start()
            _count_at_a_barrier(BARRIER_WAIT, address, 0, steps, counters, seen)
            other.join()
        lag = seen - np.arange(steps)
        if use:
            assert lag.min() == 0.0 and lag.max() <= 1.0
        else:
            assert lag[1].min() < 0.0  # (thread 1 finished long before thread 0: it saw it behind)


FLAT_RUN = '''
from quadcore import Scenario
from quadcore.engine import law
from quadcore.flight import prepare
from quadcore.simulate import simulate
seen = []
for feedforward in ("hover", "flat"):
    simulate(prepare(Scenario.from_dict({"n_drones": 2, "duration": 0.5, "controller": {"feedforward": feedforward}})))
    seen.append((law.FLAT_ERRORS._address is not None, law.HOVER_ONLY._address is not None))
print(seen)
'''


def test_only_a_flight_with_flat_feedforward_compiles_it():
    """The flat feedforward's errors are a leaf handed down to the control law: a flight without it
    is handed the stand-in and never compiles (or loads) them; a flat one then does (a process of
    its own, so that no other test has flown flat feedforward in it before)."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", FLAT_RUN], capture_output=True, text=True, check=True).stdout
    assert out.split("\n")[-2] == "[(False, True), (True, True)]"


TOY = '''
import numba as nb
from numba.core import types
from quadcore.engine.lanes import F1, I
from quadcore.engine.leaves import Leaf

@nb.njit(cache=True)
def add(w, x):
    x[0] += w

@nb.njit(cache=True)
def times(w, x):
    x[0] *= w

@nb.njit(cache=True)
def minus(w, x):
    x[0] -= w

ADD, TIMES, MINUS = Leaf(add, types.void(I, F1)), Leaf(times, types.void(I, F1)), Leaf(minus, types.void(I, F1))

@nb.njit(cache=True)
def loop(f, g, h, x):
    f(2, x)
    g(3, x)
    h(4, x)
'''
TOY_RUN = '''
import numpy as np, toy_leaves as t
from quadcore.engine import leaves
leaves.compile_beside(here=(t.ADD,), helper=(t.TIMES,), shared=(t.MINUS,))
helper, shared = t.TIMES.helper is not None, len(leaves._unclaimed)
x = np.ones(1)
t.loop(t.ADD, t.TIMES, t.MINUS, x)
stats = [2 if leaf.compiled_here else 1 for leaf in (t.TIMES, t.MINUS)]
print(helper, shared, x[0], *stats)
'''


def test_a_first_start_compiles_leaves_in_a_helper_and_a_warm_one_loads_them(tmp_path):
    """On an empty cache (a toy module's: the engine's own cold start is the browser test's) the
    probe misses the cache, so (with two cores) a helper process compiles the helper's leaves,
    which this process then loads from the cache (a cache hit here), and the shared one is
    compiled by exactly one of the two (a hit here, or a miss here); on the warm cache no helper
    starts. Calls through the leaves are right."""
    import os
    import subprocess
    import sys

    (tmp_path / "toy_leaves.py").write_text(TOY)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([str(tmp_path), os.path.dirname(os.path.dirname(os.path.abspath(__file__)))]))  # fmt: skip

    def run_toy() -> list[str]:
        return subprocess.run([sys.executable, "-c", TOY_RUN], env=env, cwd=tmp_path, capture_output=True, text=True, check=True).stdout.split()

    # each line: helper started, shared leaves left to claim, (1 + 2) × 3 − 4, and how times and
    # minus came here: 1 a cache hit (the helper compiled it), 2 a miss (compiled here)
    cold = run_toy()
    if (os.cpu_count() or 1) >= 2:
        assert cold[:4] == ["True", "1", "5.0", "1"] and cold[4] in ("1", "2")
    else:  # (on one core everything compiles here)
        assert cold == ["False", "0", "5.0", "2", "2"]
    assert run_toy() == ["False", "0", "5.0", "1", "1"]  # warm: no helper, loaded from the cache


def test_while_a_leaf_waits_for_its_helper_it_compiles_the_shared_leaves_the_helper_has_not_claimed(tmp_path, monkeypatch):
    """A shared leaf is compiled by the process that claims it first (a file of its name on the
    board, created exclusively): waiting for the helper, this process compiles the shared leaves
    still unclaimed and leaves the helper's claims to it; one claimed by the helper waits for it
    (its end, or its mark ``name.done``), then loads (or, should it have failed, compiles) here.
    The helper's side (``compile_named``) compiles only what it claims, marks it done, and removes
    the board as it ends."""
    import shutil
    import subprocess

    import numba as nb
    from numba.core import types

    from quadcore.engine import leaves
    from quadcore.engine.lanes import F1, I

    @nb.njit
    def triple(w, x):
        for q in range(w):
            x[q] *= 3.0

    leaf, theirs, ours = (leaves.Leaf(triple, types.void(I, F1)) for _ in range(3))
    ours.name = "test:ours"  # (the three share a function: names of their own for their claims)
    helper = subprocess.Popen(["sleep", "1"])
    for each in (leaf, theirs, ours):
        each.helper = helper
    for each in (leaf, theirs, ours):
        each.board, each.shared = str(tmp_path), each is not leaf
    (tmp_path / theirs.name).touch()  # the helper's claim
    leaves._unclaimed.extend([theirs, ours])
    leaf.compile()  # (not shared: it waits for the helper)
    assert helper.returncode == 0 and not leaves._unclaimed
    assert ours._address is not None and ours.helper is None and (tmp_path / "test:ours").exists()  # claimed, compiled meanwhile
    assert theirs._address is None and theirs.helper is helper  # left to the helper
    theirs.compile()  # the helper's, and it has ended: loaded (here: compiled) now
    assert theirs._address is not None and theirs.helper is helper

    marked = leaves.Leaf(triple, types.void(I, F1))  # one the helper has marked done: no wait for its end
    marked.name, marked.board, marked.helper = "test:marked", str(tmp_path), subprocess.Popen(["sleep", "30"])
    (tmp_path / "test:marked.done").touch()
    try:
        marked.compile()
        assert marked._address is not None and marked.helper.poll() is None
    finally:
        marked.helper.kill()
        marked.helper.wait()

    @nb.njit
    def twice(w, x):
        for q in range(w):
            x[q] *= 2.0

    mine, taken = leaves.Leaf(twice, types.void(I, F1)), leaves.Leaf(triple, types.void(I, F1))
    mine.name, taken.name = "test:mine", "test:taken"
    leaves._DECLARED.update({"test:mine": mine, "test:taken": taken})
    board = tmp_path / "board"
    board.mkdir()
    seen: list[set[str]] = []  # the board as the helper leaves it, just before it removes it
    real_rmtree = shutil.rmtree
    monkeypatch.setattr(shutil, "rmtree", lambda path, **kw: (seen.append({p.name for p in board.iterdir()}), real_rmtree(path, **kw)))
    try:
        (board / "test:taken").touch()  # claimed by the other process
        leaves.compile_named([], ["test:mine", "test:taken"], str(board))
    finally:
        del leaves._DECLARED["test:mine"], leaves._DECLARED["test:taken"]
    assert mine._address is not None and taken._address is None
    assert seen == [{"test:mine", "test:mine.done", "test:taken"}] and not board.exists()  # marked done, then removed


def test_a_waiting_leaf_leaves_a_shared_leaf_to_the_thread_of_this_process_that_is_compiling_it(tmp_path):
    """Threads of one process (the designer's flights, the API's runs, serve's warm-up) may ask for
    leaves at once: a leaf waiting for the helper claims only the shared leaves no other thread is
    at (their lock free). Else both would settle one leaf's claim: the waiting thread claiming it
    (and clearing its helper) and then blocking on its lock, the thread at it finding it claimed
    and waiting for a helper that never compiles it, or failing on the cleared helper."""
    import subprocess
    import threading

    import numba as nb
    from numba.core import types

    from quadcore.engine import leaves
    from quadcore.engine.lanes import F1, I

    @nb.njit
    def quarter(w, x):
        for q in range(w):
            x[q] *= 0.25

    helper = subprocess.Popen(["sleep", "0.5"])
    waiting, busy = leaves.Leaf(quarter, types.void(I, F1)), leaves.Leaf(quarter, types.void(I, F1))
    busy.name = "test:busy"
    waiting.helper = busy.helper = helper
    busy.board, busy.shared = str(tmp_path), True
    leaves._unclaimed.append(busy)
    busy._lock.acquire()  # another thread is at it
    try:
        th = threading.Thread(target=waiting.compile, daemon=True)
        th.start()
        th.join(30)
        assert not th.is_alive()  # it waited for the helper alone
        assert busy not in leaves._unclaimed and not (tmp_path / "test:busy").exists() and busy.helper is helper
    finally:
        busy._lock.release()
    assert waiting._address is not None and busy._address is None
    busy.compile()  # the thread at it: claims it (unclaimed) and compiles it
    assert busy._address is not None and busy.helper is None and (tmp_path / "test:busy").exists()


def test_a_leaf_whose_helper_failed_is_compiled_here():
    import subprocess

    import numba as nb
    from numba.core import types

    from quadcore.engine.lanes import F1, I
    from quadcore.engine.leaves import Leaf

    @nb.njit
    def double(w, x):
        for q in range(w):
            x[q] *= 2.0

    @nb.njit
    def loop(f, x):
        f(x.shape[0], x)

    leaf = Leaf(double, types.void(I, F1))
    leaf.helper = subprocess.Popen(["false"])
    x = np.arange(3.0)
    loop(leaf, x)
    np.testing.assert_array_equal(x, [0.0, 2.0, 4.0])
    assert leaf.helper.returncode == 1


def test_a_leaf_whose_helper_hangs_is_compiled_here_after_the_timeout(monkeypatch):
    import subprocess

    import numba as nb
    from numba.core import types

    from quadcore.engine import leaves
    from quadcore.engine.lanes import F1, I

    @nb.njit
    def halve(w, x):
        for q in range(w):
            x[q] *= 0.5

    monkeypatch.setattr(leaves, "HELPER_TIMEOUT_S", 0.5)
    leaf = leaves.Leaf(halve, types.void(I, F1))
    leaf.helper = subprocess.Popen(["sleep", "60"])
    leaf.compile()
    assert leaf.helper.poll() is not None  # killed
    x = np.ones(2)
    leaf.dispatcher(2, x)
    np.testing.assert_array_equal(x, [0.5, 0.5])
