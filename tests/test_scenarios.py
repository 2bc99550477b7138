"""The thesis's figures as scenario files; JSON round trip; bad scenarios refused by field."""

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, SCENARIOS
from quadcore import InputError, Model, Scenario, run

FILES = sorted(p for p in SCENARIOS.glob("*.json") if p.stem.startswith("fig"))  # the thesis's figures


def test_there_are_thesis_scenarios():
    names = {f.stem for f in FILES}
    assert {"fig09_circle_v3", "fig12_viviani_v3", "fig14_viviani_v21", "fig16_viviani_line21", "fig17_viviani_heights21"} <= names


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_thesis_scenario_linear_errors_converge_from_the_ground(path):
    sc = Scenario.load(path)
    assert sc.start.kind == "ground" and sc.duration >= 30
    flight = run(sc.with_(model=Model.LINEAR))
    err = flight.result.tracking_error()
    assert err[0].max() > 1.0  # they really start far from the track
    assert err[-1].max() < 1e-6  # and converge (thesis Figs. 10, 13, 15)
    # monotone envelope: the error over the last third stays below that of the first third
    n = len(err)
    assert err[2 * n // 3 :].max() < 1e-3 * err[: n // 3].max()


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_thesis_scenario_flies_in_the_nonlinear_model(path):
    flight = run(Scenario.load(path))
    assert flight.result.status == "ok"
    # the thesis controller ignores the thrust lost to tilt: a small steady error remains
    assert flight.metrics.steady_error < 0.1


def test_json_round_trip():
    for path in FILES:
        sc = Scenario.load(path)
        again = Scenario.from_json(sc.to_json())
        assert again == sc
        assert json.loads(again.to_json()) == json.loads(sc.to_json())


@pytest.mark.parametrize(
    "patch, field",
    [
        ({"n_drones": 0}, "n_drones"),
        ({"n_drones": 2.5}, "n_drones"),
        ({"n_drones": 100000}, "n_drones"),
        ({"track": {"kind": "spiral"}}, "track.kind"),
        ({"track": {"kind": "circle", "radius": -1}}, "track.radius"),
        ({"formation": {"shape": "diamond"}}, "formation.shape"),
        ({"formation": {"shape": "custom", "offsets": [[0, 0, 0]]}}, "formation.offsets"),
        ({"model": "quantum"}, "model"),
        ({"controller": {"poles": {"x": [-1, -2, -3, 1]}}}, "controller.poles.x[3]"),
        ({"controller": {"poles": {"z": [[-1, 1], -2]}}}, "controller.poles.z"),
        ({"controller": {"poles": {"yaw": [-1]}}}, "controller.poles.yaw"),
        ({"start": {"kind": "positions", "positions": [[0, 0, 0]]}}, "start.positions"),
        ({"start": {"kind": "teleport"}}, "start.kind"),
        ({"duration": 0}, "duration"),
        ({"duration": -3}, "duration"),
        ({"sample_rate": 0}, "sample_rate"),
        ({"params": {"m": -1}}, "params.m"),
        ({"params": {"mass": 1}}, "params.mass"),
        ({"limits": {"tilt_limit": 500}}, "limits.tilt_limit"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_scenarios_are_refused_by_field(patch, field):
    data = json.loads(Scenario(n_drones=3).to_json())
    data.update(patch)
    with pytest.raises(InputError) as err:
        Scenario.from_dict(data)
    assert err.value.field == field, str(err.value)


def test_non_finite_and_malformed_json():
    with pytest.raises(InputError, match="duration"):
        Scenario.from_dict({"duration": float("nan")})
    with pytest.raises(InputError, match="malformed JSON"):
        Scenario.from_json("{not json")


def test_core_never_imports_the_app_layer():
    code = "import sys, quadcore; quadcore.run(quadcore.Scenario(duration=1.0)); " \
           "bad = [m for m in ('app', 'viser', 'fastapi', 'pydantic', 'uvicorn') if m in sys.modules]; " \
           "assert not bad, bad"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_normal_offsets_keep_the_thesis_v_apart():
    """fig14's design with offset_mode "normal", linear model from the reference start: no pair
    closer than 0.25 m (the thesis's radius mode brings #1 and #2 to 0.000 m at t ≈ 26.7 s)."""
    base = Scenario.load(SCENARIOS / "fig14_viviani_v21.json").to_dict()
    base.update(model="linear", start={"kind": "reference"})
    radius = run(Scenario.from_dict(base)).metrics
    base["formation"]["offset_mode"] = "normal"
    normal = run(Scenario.from_dict(base)).metrics
    assert radius.min_separation < 0.01
    assert normal.min_separation > 0.25, normal.min_separation


@pytest.mark.parametrize("name, n", [("designer_default", 21), ("show40_viviani_heights", 40)])
def test_the_designers_default_and_the_40_drone_show_fly_with_no_warning_on_both_models(name, n):
    """The designer's first design and the 40-drone show keep every limit on both models (no tilt,
    saturation, settling, separation or transition warning), and still show what the product is
    for: a 3-D formation, a formation change, a take-off and a landing."""
    sc = Scenario.load(SCENARIOS / f"{name}.json")
    assert sc.n_drones == n and sc.track.kind == "viviani" and sc.formation.offset_mode == "normal"
    assert sc.formation.shape == "heights" and sc.formation.height_step > 0  # 3-D: drones on different heights
    assert sc.takeoff is not None and sc.landing is not None and sc.formation_changes
    assert sc.landing.at + sc.landing.duration <= sc.duration  # landed inside the flight
    for model in (Model.NONLINEAR, Model.LINEAR):
        m = run(sc.with_(model=model)).metrics
        assert m.warnings == (), [w.message for w in m.warnings]
        assert m.min_separation > sc.limits.safety_distance * 1.1  # with a margin, not by luck
        assert m.max_tilt < sc.limits.tilt_limit * 0.9
        assert m.saturated_fraction == 0.0
        assert len(m.transitions) == 2 + len(sc.formation_changes) and all(t.safe for t in m.transitions)


def test_below_start_puts_each_drone_under_its_reference():
    sc = Scenario.load(SCENARIOS / "designer_default.json")
    f = run(sc.with_(duration=1.0, takeoff=None, landing=None, formation_changes=()))
    np.testing.assert_allclose(f.result.positions[0, :, :2], f.result.references[0, :, :2], atol=1e-12)
    np.testing.assert_allclose(f.result.positions[0, :, 2], 0.0)
