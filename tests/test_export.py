"""Exports parsed back with independent readers and compared with the planned paths."""

import csv
import io
import json
import zipfile

import numpy as np
import pytest
import yaml
from numpy.polynomial import polynomial as P
from scipy.interpolate import BPoly

from conftest import SCENARIOS
from quadcore import InputError, Scenario
from quadcore.export import ExportOptions, export, grounded, planned_path

THESIS = ["fig09_circle_v3", "fig12_viviani_v3", "fig14_viviani_v21", "fig16_viviani_line21", "fig17_viviani_heights21"]
SHOW = {"n_drones": 5, "duration": 30.0, "start": {"kind": "below"}, "takeoff": {"duration": 4.0},
        "formation_changes": [{"at": 10.0, "duration": 4.0, "formation": {"shape": "line", "spacing": 1.2}}],
        "landing": {"at": 25.0, "duration": 5.0}}  # fmt: skip


def unzip(exp):
    z = zipfile.ZipFile(io.BytesIO(exp.zip_bytes()))
    return {name: z.read(name) for name in z.namelist()}


def read_crazyflie(text):
    rows = list(csv.reader(io.StringIO(text)))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    assert header == ["Duration"] + [f"{c}^{k}" for c in ("x", "y", "z", "yaw") for k in range(8)]
    return body[:, 0], body[:, 1:].reshape(-1, 4, 8)


def eval_crazyflie(durations, coeffs, t, der=0):
    knots = np.concatenate([[0.0], np.cumsum(durations)])
    p = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(durations) - 1)
    out = np.empty((len(t), 3))
    for q, (pp, tt) in enumerate(zip(p, t, strict=True)):
        for c in range(3):
            out[q, c] = P.polyval(tt - knots[pp], P.polyder(coeffs[pp, c], der) if der else coeffs[pp, c])
    return out


@pytest.mark.parametrize("name", THESIS)
def test_crazyflie_pieces_follow_the_planned_paths_within_2_cm(name):
    sc, _ = grounded(Scenario.load(SCENARIOS / f"{name}.json"))  # (as the export flies it: from the ground and back)
    exp = export(sc, ExportOptions(format="crazyflie", allow_unsafe=True))
    files = unzip(exp)
    assert exp.summary["max_deviation"] <= 0.02
    t = np.linspace(0.0, sc.duration, 1501)
    want = planned_path(sc, t)[:, :, :3, 0]
    robots = yaml.safe_load(files["crazyflies.yaml"])["robots"]
    assert len(robots) == sc.n_drones
    for j, name_j in enumerate(exp.summary["drones"]):
        durations, coeffs = read_crazyflie(files[f"{name_j}.csv"].decode())
        assert 2 <= len(durations) <= 31 and np.all(durations > 0)
        assert np.sum(durations) == pytest.approx(sc.duration)
        got = eval_crazyflie(durations, coeffs, t)
        assert np.linalg.norm(got - want[:, j], axis=1).max() <= exp.summary["deviation_per_drone"][j] + 1e-12
        assert robots[name_j]["enabled"] is True and len(robots[name_j]["initial_position"]) == 3


def test_crazyflie_pieces_join_continuously_to_the_3rd_derivative_and_the_show_lands():
    sc = Scenario.from_dict(SHOW)
    exp = export(sc, ExportOptions(format="crazyflie", pieces=17, allow_unsafe=True))
    files = unzip(exp)
    durations, coeffs = read_crazyflie(files["cf3.csv"].decode())
    assert len(durations) == 17
    knots = np.cumsum(durations)[:-1]
    for der in range(4):
        left = eval_crazyflie(durations, coeffs, knots - 1e-9, der)
        right = eval_crazyflie(durations, coeffs, knots + 1e-9, der)
        np.testing.assert_allclose(left, right, rtol=0, atol=1e-5 * (1 + np.abs(left).max()))
    # the show starts and ends on the ground, at the drone's initial position
    robots = yaml.safe_load(files["crazyflies.yaml"])["robots"]
    start = eval_crazyflie(durations, coeffs, np.array([0.0, sc.duration]))
    np.testing.assert_allclose(start[0], robots["cf3"]["initial_position"], atol=1e-9)
    np.testing.assert_allclose(start[1], robots["cf3"]["initial_position"], atol=1e-6)
    assert start[0, 2] == pytest.approx(0.0, abs=1e-9)


def test_skyc_bezier_curves_follow_the_planned_paths():
    sc = Scenario.from_dict(SHOW)
    exp = export(sc, ExportOptions(format="skyc", segment=0.5, allow_unsafe=True))
    show = json.loads(unzip(exp)["show.json"])
    assert show["version"] == 1
    v = show["settings"]["validation"]
    assert v["minDistance"] == sc.limits.safety_distance and v["maxAltitude"] > 0
    t = np.linspace(0.0, sc.duration, 3001)
    want = planned_path(sc, t)[:, :, :3, 0]
    assert len(show["swarm"]["drones"]) == sc.n_drones
    for j, drone in enumerate(show["swarm"]["drones"]):
        assert drone["type"] == "generic"
        s = drone["settings"]
        traj = s["trajectory"]
        assert traj["version"] == 1 and traj["takeoffTime"] == 0.0 and traj["landingTime"] == pytest.approx(sc.duration)
        pts = traj["points"]
        times = [p[0] for p in pts]
        assert np.all(np.diff(times) > 0)
        np.testing.assert_allclose(pts[0][1], s["home"], atol=1e-9)  # it takes off from home
        # each segment: the previous point, the control points, this point; evaluated with scipy's Bernstein polynomials
        got = np.empty((len(t), 3))
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            ctrl = np.array([a[1], *b[2], b[1]])
            bp = BPoly(ctrl[:, None, :], [a[0], b[0]])
            mask = (t >= a[0]) & (t <= b[0])
            got[mask] = bp(t[mask])[:, 0, :] if bp(t[mask]).ndim == 3 else bp(t[mask])
        err = np.linalg.norm(got - want[:, j], axis=1).max()
        assert err <= exp.summary["deviation_per_drone"][j] + 1e-9
    assert exp.summary["max_deviation"] <= 0.02


def test_skybrush_csv_rows_follow_the_planned_paths():
    sc, _ = grounded(Scenario.load(SCENARIOS / "fig14_viviani_v21.json"))
    exp = export(sc, ExportOptions(format="skybrush-csv", csv_rate=10.0, allow_unsafe=True))
    files = unzip(exp)
    t_dense = np.linspace(0.0, sc.duration, 6001)
    want = planned_path(sc, t_dense)[:, :, :3, 0]
    for j, name in enumerate(exp.summary["drones"]):
        rows = list(csv.DictReader(io.StringIO(files[f"{name}.csv"].decode())))
        assert list(rows[0]) == ["Time_msec", "x", "y", "z", "Red", "Green", "Blue"]
        ms = np.array([float(r["Time_msec"]) for r in rows])
        assert np.all(np.diff(ms) > 0) and ms[0] == 0 and ms[-1] == 1000 * sc.duration
        xyz = np.array([[float(r[c]) for c in "xyz"] for r in rows])
        got = np.column_stack([np.interp(t_dense, ms / 1000, xyz[:, c]) for c in range(3)])
        assert np.linalg.norm(got - want[:, j], axis=1).max() <= exp.summary["deviation_per_drone"][j] + 1e-12
        assert all(0 <= int(rows[0][c]) <= 255 for c in ("Red", "Green", "Blue"))
    assert exp.summary["max_deviation"] <= 0.02


def test_fit_into_a_room_scales_the_design_and_time_within_the_limits():
    sc = Scenario.from_dict(SHOW)
    opts = ExportOptions(format="crazyflie", room=(4.0, 4.0, 2.0), max_speed=0.5, max_acceleration=1.0, allow_unsafe=True)
    exp = export(sc, opts)
    fit = exp.summary["fit"]
    assert fit["scale"] < 1 and fit["time_scale"] > 1
    files = unzip(exp)
    t = np.linspace(0.0, exp.summary["duration"], 4001)
    for name in exp.summary["drones"]:
        d, c = read_crazyflie(files[f"{name}.csv"].decode())
        pos = eval_crazyflie(d, c, t)
        vel = eval_crazyflie(d, c, t, der=1)
        acc = eval_crazyflie(d, c, t, der=2)
        # (the fit reads the path's extent and peaks at 200 Hz: the box holds to 1 mm, the limits to 0.1 %)
        assert np.all(np.abs(pos[:, :2]) <= 2.0 + 1e-3) and np.all(pos[:, 2] >= -1e-3) and np.all(pos[:, 2] <= 2.0 + 1e-3)
        assert np.linalg.norm(vel, axis=1).max() <= 0.5 * 1.001
        assert np.linalg.norm(acc, axis=1).max() <= 1.0 * 1.001
    assert exp.summary["duration"] == pytest.approx(sc.duration * fit["time_scale"])


def test_the_summary_carries_the_flights_warnings():
    sc = Scenario.load(SCENARIOS / "fig14_viviani_v21.json")
    exp = export(sc, ExportOptions(format="skyc", allow_unsafe=True))
    codes = [w["code"] for w in exp.summary["warnings"]]
    assert codes[0] == "unsafe" and "separation" in codes and not exp.summary["safe"]
    assert exp.summary["flight"]["status"] == "ok"
    top = planned_path(sc, np.array([0.0, sc.duration]))[:, :, 2, 0].max(axis=1)  # the highest drone at the start and the end
    assert exp.summary["ground"] == {"takeoff": [0.0, np.ceil(top[0] / 0.5)], "landing": [30.0, 30.0 + np.ceil(top[1] / 0.5)]}


def test_an_added_landing_starts_once_the_added_take_off_has_ended():
    """A design higher than its own length climbs longer than it flies (50 m steps: 106 s at
    0.5 m/s, the design 30 s): the landing added starts when the take-off ends, from the heights
    the plan has then (it was put at the design's end, inside the climb, and refused)."""
    sc = Scenario.from_dict({"formation": {"shape": "heights", "spacing": 49.2, "height_step": 50.0, "lag": 11.3}, "sample_rate": 50})
    g, added = grounded(sc, "add")
    climb = np.ceil(planned_path(sc, np.array([0.0]))[0, :, 2, 0].max() / 0.5)
    assert climb > sc.duration and added["takeoff"] == [0.0, climb] and g.takeoff.duration == climb
    down = np.ceil(planned_path(sc, np.array([climb]))[0, :, 2, 0].max() / 0.5)
    assert added["landing"] == [climb, climb + down] and g.landing.at == climb and g.duration == climb + down
    path = planned_path(g, np.array([0.0, g.duration]))[:, :, 2, 0]
    assert np.allclose(path, 0.0, atol=1e-9)  # from the ground and back to it


@pytest.mark.parametrize("data, field", [
    ({"format": "px4"}, "format"),
    ({"pieces": 32}, "pieces"),
    ({"pieces": 1}, "pieces"),
    ({"pieces": 91, "encoding": "compressed"}, "pieces"),
    ({"encoding": "bezier"}, "encoding"),
    ({"ground": "air"}, "ground"),
    ({"allow_unsafe": 1}, "allow_unsafe"),
    ({"room": [4, 4]}, "room"),
    ({"room": [4, 0, 2]}, "room[1]"),
    ({"max_speed": 0}, "max_speed"),
])  # fmt: skip
def test_bad_export_options_name_their_field(data, field):
    with pytest.raises(InputError) as err:
        ExportOptions.from_dict(data)
    assert err.value.field == field


def test_a_show_stretched_past_what_a_crazyflie_holds_is_refused_naming_the_limit_that_stretched_it():
    """skyc fits each drone's show into a Crazyflie's trajectory memory with fewer, longer
    compressed pieces; past 65.535 s a piece no longer exists, so a show slowed that far (here
    ×420 by max_speed) is refused naming max_speed, with how long a show this memory holds (it was
    refused naming the room, which the request did not set). A little faster, it exports."""
    sc = Scenario.from_dict(SHOW)
    with pytest.raises(InputError) as err:
        export(sc, ExportOptions(format="skyc", max_speed=0.02, allow_unsafe=True))
    assert err.value.field == "max_speed" and "a piece lasts at most 65.535 s" in err.value.message, err.value
    exp = export(sc, ExportOptions(format="skyc", max_speed=0.05, allow_unsafe=True))
    assert exp.summary["fit"]["time_scale"] > 100 and exp.summary["memory"]["fits"]
    assert exp.summary["duration"] / exp.summary["pieces_per_drone"] <= 65.535
