"""Output formats: npz loads in one line and holds exactly what JSON and the core hold."""

import io
import json

import numpy as np
from fastapi.testclient import TestClient

from app.api import create_app
from app.cli import main
from app.outputs import FORMATS, OutputOptions, format_for_path
from conftest import SCENARIOS
from quadcore import Scenario, run

client = TestClient(create_app())
SMALL = dict(json.loads((SCENARIOS / "fig09_circle_v3.json").read_text()), duration=4.0, sample_rate=25.0)


def test_npz_from_the_api_equals_the_core():
    r = client.post("/api/simulate?format=npz&include=states,rotors,inputs", json=SMALL)
    assert r.status_code == 200 and r.headers["content-type"] == "application/x-npz"
    f = np.load(io.BytesIO(r.content))  # one line, no pickle
    flight = run(Scenario.from_dict(SMALL), record_states=True, record_rotors=True)
    np.testing.assert_array_equal(f["positions"], flight.result.positions)
    np.testing.assert_array_equal(f["t"], flight.result.t)
    np.testing.assert_array_equal(f["states"], flight.result.states)
    np.testing.assert_array_equal(f["rotor_speeds"], flight.result.rotor_speeds)
    assert f["inputs"].shape == (len(flight.result.t), 3, 4)
    meta = json.loads(str(f["summary"]))
    assert meta["status"] == "ok" and meta["metrics"]["min_separation"] == flight.metrics.min_separation
    j = client.post("/api/simulate?include=states", json=SMALL).json()
    np.testing.assert_array_equal(np.array(j["positions"]), f["positions"])  # JSON and npz agree


def test_npz_by_accept_header_and_thinning():
    r = client.post("/api/simulate?output_rate=5", json=SMALL, headers={"accept": "application/x-npz"})
    f = np.load(io.BytesIO(r.content))
    assert f["t"].shape == (21,) and f["t"][1] == 0.2


def test_cli_writes_npz(tmp_path, capsys):
    out = tmp_path / "flight.npz"
    assert main(["simulate", str(SCENARIOS / "fig09_circle_v3.json"), "--duration", "2", "--out", str(out)]) == 0
    f = np.load(out)
    assert f["positions"].shape == (201, 3, 3)
    assert main(["simulate", str(SCENARIOS / "fig09_circle_v3.json"), "--out", str(tmp_path / "f.xlsx")]) == 2
    assert "--out" in capsys.readouterr().err


def test_every_format_is_registered_with_a_distinct_suffix():
    assert len({f.suffix for f in FORMATS.values()}) == len(FORMATS)
    for f in FORMATS.values():
        assert format_for_path(f"x{f.suffix}") is f
    assert OutputOptions.parse("states, rotors").numbers_per_sample() == 10 + 12 + 4
