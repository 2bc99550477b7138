"""The estimator's loop vectorised over drones (``_lanes.estimator_block``) flies the scalar loop's
flights to rounding: third- and fourth-order steps, integral action, a plan's blends, wind and
drag, saturated rotors (the refined steps), a divergence, blocks of many drones; the flights it
does not take keep the scalar loop; its sines and cosines are libm's within 2 units in the last place.

Tolerance: the lanes' sin and cos differ from libm's by at most 2 ulp (2.2e-16), each step's
rounding then decays in the stable closed loop: 30 s flights end 3e-14 m apart. 1e-9 (m, rad, rad/s
relative) is five orders above that and three below the integrator's own error (1e-6 m)."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest

from quadcore import _lanes
from quadcore.scenario import Scenario, run

simulate_module = importlib.import_module("quadcore.simulate")  # (the package exports the function simulate)

KALMAN = {"estimator": {"kind": "kalman"}, "noise": {"position": 0.02, "angles": 0.01}, "seed": 3}
WINDY = {"params": {"drag": [0.25, 0.25, 0.25]}, "environment": {"wind": [4.0, 1.0, 0.0], "turbulence": {"seed": 1}}}
FIELDS = ("positions", "attitudes", "references", "states", "rotor_speeds", "estimates", "max_tilt", "max_tilt_time",
          "max_rotor_speed", "saturated_fraction", "t")  # fmt: skip


def both(monkeypatch, data: dict, alone: bool = False):
    """The flight of ``data`` by the scalar loop and by the lanes, and how many blocks the lanes flew."""
    blocks = []
    block = _lanes.estimator_block

    def counted(j0, j1, *args):
        blocks.append(j1 - j0)
        return block(j0, j1, *args)

    monkeypatch.setattr(_lanes, "estimator_block", counted)
    sc = Scenario.from_dict(data)
    flights = []
    for lanes in (False, True):
        monkeypatch.setattr(simulate_module, "LANES", lanes)
        if alone:
            with simulate_module.flights_in_this_thread():
                flights.append(run(sc, record_states=True, record_rotors=True).result)
        else:
            flights.append(run(sc, record_states=True, record_rotors=True).result)
    return flights[0], flights[1], blocks


def assert_same(a, b):
    for name in FIELDS:
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-9, atol=1e-9, err_msg=name)
    assert (b.status, b.message, b.diverged_at, b.diverged_drones, b.order, b.step) == (
        a.status, a.message, a.diverged_at, a.diverged_drones, a.order, a.step)  # fmt: skip


def test_a_windy_kalman_flight_in_blocks_of_many_drones(monkeypatch):
    data = {"n_drones": 21, "duration": 6, "model": "nonlinear", "runs": 4, "sensing": KALMAN, **WINDY,
            "track": {"kind": "viviani", "radius": 4, "angular_speed": 0.3, "height": 6}}  # fmt: skip
    scalar, lanes, blocks = both(monkeypatch, data, alone=True)
    assert blocks == [42, 42]  # 84 drones in one thread: two blocks of at most LANES
    assert lanes.order == 3 and lanes.status == "ok"
    assert lanes.saturated_fraction.max() == 0.0
    assert_same(scalar, lanes)


@pytest.mark.parametrize("integral", [False, True])
def test_fourth_order_steps_and_integral_action_with_an_observer(monkeypatch, integral):
    fast = {"x": [-6, -7, -8, -9], "y": [-6, -7, -8, -9], "z": [-6, -8], "yaw": [-6, -8]}
    extra = [-2.0] if integral else []  # the integrator's pole
    poles = {"x": [-3, -3.2, -3.4, -3.6] + extra, "y": [-3, -3.2, -3.4, -3.6] + extra, "z": [-3, -3.5] + extra,
             "yaw": [-3, -3.5] + extra}  # fmt: skip
    data = {"n_drones": 5, "duration": 5, "model": "nonlinear", **WINDY, "controller": {"integral": integral, "poles": poles},
            "sensing": {**KALMAN, "estimator": {"kind": "observer", "poles": fast}}}  # fmt: skip
    scalar, lanes, blocks = both(monkeypatch, data)
    assert blocks and lanes.order == 4  # h·|p| = 0.01·3.6 > 0.0271: RK4's steps
    assert lanes.states.shape[1] == 5 and lanes.estimates is not None
    assert_same(scalar, lanes)


def test_a_formation_change_with_a_kalman_filter(monkeypatch):
    data = {"n_drones": 6, "duration": 9, "model": "nonlinear", "sensing": KALMAN,
            "formation_changes": [{"at": 2.0, "duration": 3.0, "formation": {"shape": "line", "spacing": 1.2}}]}  # fmt: skip
    scalar, lanes, blocks = both(monkeypatch, data)
    assert blocks
    assert_same(scalar, lanes)


def test_saturated_rotors_take_the_refined_steps(monkeypatch):
    fast = {"x": [-6, -6.5, -7, -7.5], "y": [-6, -6.5, -7, -7.5], "z": [-6, -7], "yaw": [-3, -3]}
    data = {"n_drones": 5, "duration": 6, "model": "nonlinear", "sensing": KALMAN, "controller": {"poles": fast}}
    scalar, lanes, blocks = both(monkeypatch, data)
    assert blocks and lanes.saturated_fraction.max() > 0
    assert_same(scalar, lanes)


def test_a_divergence_stops_the_same_drones_at_the_same_sample(monkeypatch):
    wild = {"x": [-9, -9.2, -9.4, -9.6], "y": [-9, -9.2, -9.4, -9.6]}  # fast, yet steps of a sample (h·|p| < 0.1)
    data = {"n_drones": 5, "duration": 8, "model": "nonlinear", "sensing": KALMAN, "controller": {"poles": wild},
            "start": {"kind": "ground"}}  # fmt: skip
    scalar, lanes, blocks = both(monkeypatch, data)
    assert blocks and lanes.status == "diverged" and lanes.step == 0.01
    assert_same(scalar, lanes)


@pytest.mark.parametrize("change", [{"sensing": {**KALMAN, "rate": 25.0}}, {"controller": {"feedforward": "flat"}}])
def test_coarser_steps_and_flat_feedforward_keep_the_scalar_loop(monkeypatch, change):
    data = {"n_drones": 3, "duration": 3, "model": "nonlinear", "sensing": KALMAN, **change}
    scalar, lanes, blocks = both(monkeypatch, data)
    assert blocks == []
    assert_same(scalar, lanes)


def test_the_lanes_sines_and_cosines_are_libms_within_two_ulp():
    rng = np.random.default_rng(7)
    for bound in (1.6, 7.0, 1e2, 1e4):  # attitudes, and the references' ω τ over long flights
        x = np.concatenate([rng.uniform(-bound, bound, 20_000), [0.0, -0.0, math.pi / 4, -math.pi / 2, 5e-324]])
        got = np.array([_lanes.sincos.py_func(v) for v in x])
        want = np.array([(math.sin(v), math.cos(v)) for v in x])
        # 2 ulp; near a zero of sin or cos (cos(−π/2) = 6e-17) the reduction's error, 1e-31 absolute, decides
        assert np.all(np.abs(got - want) <= np.maximum(2 * np.spacing(np.abs(want)), 1e-30)), bound
