"""The five thesis scenarios, linear and nonlinear, fly exactly as recorded before the field
declarations, the controller seam and the kernel argument groups were introduced (main at
7b2b776): positions and attitudes every 50th sample, every metric and every warning."""

import hashlib
import json

import numpy as np
import pytest

from app.outputs import metrics_dict
from conftest import ROOT, SCENARIOS
from quadcore import Scenario, run

DATA = ROOT / "tests" / "data"
RECORDED = json.loads((DATA / "thesis_flights.json").read_text())
ARRAYS = np.load(DATA / "thesis_flights.npz")


@pytest.mark.parametrize("key", sorted(RECORDED))
def test_thesis_flight_is_as_recorded(key):
    name, model = key.rsplit(".", 1)
    flight = run(Scenario.load(SCENARIOS / f"{name}.json").with_(model=model))
    want = RECORDED[key]
    r = flight.result
    assert len(r.t) == want["n_t"]
    # bit for bit on this machine kind; the digest says so for the whole array
    np.testing.assert_array_equal(r.positions[::50], ARRAYS[f"{key}.positions"])
    np.testing.assert_array_equal(r.attitudes[::50], ARRAYS[f"{key}.attitudes"])
    assert hashlib.sha256(np.ascontiguousarray(r.positions).tobytes()).hexdigest() == want["sha256_positions"]
    got = metrics_dict(flight)
    for k, v in want["metrics"].items():
        if k.endswith("_time") or k.startswith("settling"):
            # times are now k / sample_rate instead of k · (1 / sample_rate): equal to the sample
            assert got[k] == pytest.approx(v, abs=1e-9, rel=0), k
        else:
            assert got[k] == v, k
    # the warnings say what they said, and now also where (and, for the thesis's Viviani V, why)
    messages = [w.message for w in flight.metrics.warnings]
    assert len(messages) == len(want["warnings"])
    for got_m, want_m in zip(messages, want["warnings"], strict=True):
        assert got_m.startswith(want_m.rsplit(":", 1)[0]), (got_m, want_m)
        assert want_m.rsplit(":", 1)[1].strip() in got_m
