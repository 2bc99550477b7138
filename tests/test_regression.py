"""The five thesis scenarios, linear and nonlinear, fly as recorded before the field
declarations, the controller seam and the one flight engine were introduced (main at 7b2b776):
positions and attitudes every 50th sample within 1e-9 (m, rad), every metric within 1e-9 (m, s)
and every warning.

The engine evaluates the same equations in another order (a block's harmonics by the angle
difference, sin and cos over lanes by Cephes's polynomials, the hover law's sums as before): the
flights are those recorded to rounding (3.6e-15 m nonlinear, 1.9e-13 m linear, measured), not to
the bit; the digest of the whole array then differs, and where two pairs of drones are equally
close to 1e-16 m (fig16's symmetric line) either may be named.
"""

import json

import numpy as np
import pytest

from app.outputs import metrics_dict
from conftest import ROOT, SCENARIOS
from quadcore import Scenario, run

DATA = ROOT / "tests" / "data"
ADDED_SINCE_RECORDING = ("plan_separation", "cone")  # warning codes newer than thesis_flights.json
RECORDED = json.loads((DATA / "thesis_flights.json").read_text())
ARRAYS = np.load(DATA / "thesis_flights.npz")


@pytest.mark.parametrize("key", sorted(RECORDED))
def test_thesis_flight_is_as_recorded(key):
    name, model = key.rsplit(".", 1)
    flight = run(Scenario.load(SCENARIOS / f"{name}.json").with_(model=model))
    want = RECORDED[key]
    r = flight.result
    assert len(r.t) == want["n_t"]
    np.testing.assert_allclose(r.positions[::50], ARRAYS[f"{key}.positions"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.attitudes[::50], ARRAYS[f"{key}.attitudes"], rtol=0, atol=1e-9)
    got = metrics_dict(flight)
    for k, v in want["metrics"].items():
        if k == "min_separation_pair" and v is not None and got[k] != v:  # a tie: the recorded pair is as close
            i, j = v
            d = np.linalg.norm(r.positions[:, i] - r.positions[:, j], axis=1).min()
            assert d == pytest.approx(got["min_separation"], abs=1e-9), k
        elif isinstance(v, float) or (isinstance(v, list) and v and isinstance(v[0], float)):
            assert got[k] == pytest.approx(v, abs=1e-9, rel=0), k  # m, s, rad/s, deg: to rounding
        else:
            assert got[k] == v, k
    # the warnings say what they said, and now also where (and, for the thesis's Viviani V, why); the
    # codes added since the recording (the plan's own verdict, the cone note) come on top, judged here
    added = [w for w in flight.metrics.warnings if w.code in ADDED_SINCE_RECORDING]
    meets = flight.metrics.plan_breaks
    assert [w.code for w in added if w.code == "plan_separation"] == (["plan_separation"] if meets else [])
    if meets:  # the thesis's Viviani V: its radius offsets meet on the plan itself
        assert name != "fig09_circle_v3" and flight.metrics.planned_min_separation < 1e-3
    messages = [w.message for w in flight.metrics.warnings if w.code not in ADDED_SINCE_RECORDING]
    assert len(messages) == len(want["warnings"])
    tie = want["metrics"].get("min_separation_pair") != got["min_separation_pair"]
    for got_m, want_m in zip(messages, want["warnings"], strict=True):
        if tie:  # the other of two equally close pairs
            (a, b), (c, d) = want["metrics"]["min_separation_pair"], got["min_separation_pair"]
            want_m = want_m.replace(f"#{a} and #{b}", f"#{c} and #{d}")
        assert got_m.startswith(want_m.rsplit(":", 1)[0]), (got_m, want_m)
        assert want_m.rsplit(":", 1)[1].strip() in got_m
