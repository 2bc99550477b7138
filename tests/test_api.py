"""REST API: every endpoint, values against quadcore, every 422 path, a fuzz that finds no 5xx."""

import csv
import io
import json
import os
import re

import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.api import create_app
from conftest import SCENARIOS
from quadcore import Scenario, run

client = TestClient(create_app())
SMALL = json.loads((SCENARIOS / "fig09_circle_v3.json").read_text())
SMALL["duration"] = 5.0
SMALL["sample_rate"] = 20.0


def test_health_and_home():
    assert client.get("/api/health").json() == {"status": "ok", "compiled": True}  # no warm-up in this process
    r = client.get("/")
    assert r.status_code == 200 and "formation-designer" in r.text and "/docs" in r.text
    docs = client.get("/docs")
    assert docs.status_code == 200
    assets = re.findall(r'(?:src|href)="([^"]+)"', docs.text) + re.findall(r"url: '([^']+)'", docs.text)
    assert assets and not [a for a in assets if a.startswith(("http:", "https:", "//"))], assets  # works offline
    for a in assets:
        assert client.get(a).status_code == 200, a
    assert "/api/simulate" in client.get("/openapi.json").json()["paths"]


def test_catalog_lists_registries_and_default():
    cat = client.get("/api/catalog").json()
    assert set(cat["tracks"]) == {"circle", "viviani", "lemniscate", "helix", "line"}
    assert set(cat["formations"]["shapes"]) == {"v", "line", "heights", "column", "custom"}
    assert cat["models"] == ["linear", "nonlinear"]
    assert set(cat["start_kinds"]) == {"reference", "ground", "below", "positions"}
    assert cat["tracks"]["circle"]["parameters"]["radius"]["unit"] == "m"
    Scenario.from_dict(cat["default_scenario"])  # the default is itself valid
    assert cat["budget"]["max_drone_samples"] >= 1000 * 3001


def test_simulate_matches_the_core():
    r = client.post("/api/simulate", json=SMALL)
    assert r.status_code == 200
    body = r.json()
    direct = run(Scenario.from_dict(SMALL))
    assert body["status"] == "ok"
    n_t = len(direct.result.t)
    assert np.shape(body["positions"]) == (n_t, 3, 3)
    np.testing.assert_allclose(body["positions"], direct.result.positions, rtol=1e-12)
    np.testing.assert_allclose(body["references"], direct.result.references, rtol=1e-12)
    np.testing.assert_allclose(body["tracking_error"], direct.result.tracking_error(), rtol=1e-12, atol=1e-15)
    assert body["metrics"]["min_separation"] == pytest.approx(direct.metrics.min_separation)
    assert body["metrics"]["max_tilt_deg"] == pytest.approx(direct.metrics.max_tilt)


def test_simulate_extras_and_thinning():
    r = client.post("/api/simulate?include=states,inputs,rotors&output_rate=5", json=SMALL)
    assert r.status_code == 200
    body = r.json()
    assert len(body["t"]) == 26 and body["t"][1] == pytest.approx(0.2)
    assert np.shape(body["states"]) == (26, 3, 12)
    assert np.shape(body["rotor_speeds"]) == (26, 3, 4)
    # inputs realise the rotor speeds through the mixer: hover thrust when level and still
    u = np.array(body["inputs"])
    w = np.array(body["rotor_speeds"])
    from quadcore import QuadParams
    p = QuadParams()
    np.testing.assert_allclose(u[..., 0] + p.m * p.g, p.k * (w**2).sum(axis=2), rtol=1e-9)


def test_simulate_csv():
    for r in (client.post("/api/simulate?format=csv", json=SMALL), client.post("/api/simulate", json=SMALL, headers={"accept": "text/csv"})):
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
        rows = list(csv.reader(io.StringIO(r.text.split("\n", 1)[1])))
        assert rows[0][:5] == ["t", "drone", "x", "y", "z"]
        assert len(rows) - 1 == 101 * 3
        first = Scenario.from_dict(SMALL)
        x0 = run(first).result.positions[0, 1, 0]
        assert float(rows[2][2]) == pytest.approx(x0, abs=1e-5)


def test_diverged_flight_is_a_result_without_nan():
    bad = dict(SMALL, controller={"poles": {"x": [-30, -32, -34, -36], "y": [-30, -32, -34, -36]}})
    r = client.post("/api/simulate", json=bad)
    assert r.status_code == 200
    assert "NaN" not in r.text and "Infinity" not in r.text
    body = r.json()
    assert body["status"] == "diverged" and body["diverged_at"] > 0
    assert body["warnings"][0]["code"] == "diverged"


def test_analyze_matches_the_core():
    body = client.post("/api/analyze", json=SMALL).json()
    assert body["controllability_rank"] == 12 and body["observability_rank"] == 12
    want = np.sort_complex(Scenario.from_dict(SMALL).poles.all())
    got = np.sort_complex(np.array([complex(*e) for e in body["closed_loop_eigenvalues"]]))
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert body["in_cone"] is True
    assert set(body["settling_times"]) == {"x", "y", "z", "yaw"}
    assert np.shape(body["A"]) == (12, 12)


@pytest.mark.parametrize(
    "patch, field",
    [
        ({"n_drones": 0}, "n_drones"),
        ({"n_drones": 10_001}, "n_drones"),
        ({"duration": float("inf")}, "duration"),
        ({"track": {"kind": "spiral"}}, "track.kind"),
        ({"formation": {"shape": "blob"}}, "formation.shape"),
        ({"model": "magic"}, "model"),
        ({"controller": {"poles": {"x": [-1, -2, -3, 0.1]}}}, "controller.poles.x[3]"),
        ({"controller": {"poles": {"z": [[-1, 2], -1]}}}, "controller.poles.z"),
        ({"controller": {"poles": {"yaw": [-1, -2, -3]}}}, "controller.poles.yaw"),
        ({"start": {"kind": "positions", "positions": [[0, 0, 0]]}}, "start.positions"),
        ({"duration": 0}, "duration"),
        ({"duration": -1}, "duration"),
        ({"sample_rate": 0}, "sample_rate"),
        ({"n_drones": 2000, "duration": 60, "sample_rate": 100}, "n_drones"),  # over the work budget
        ({"formation_changes": [{"at": 1.0, "duration": 2.0}, {"at": 2.0, "duration": 1.0}]}, "formation_changes[1].at"),
        ({"formation_changes": [{"at": 1.0, "duration": -2.0}]}, "formation_changes[0].duration"),
        ({"formation_changes": [{"at": 1.0, "formation": {"shape": "w"}}]}, "formation_changes[0].formation.shape"),
        ({"landing": {"at": 4.0, "duration": 3.0}}, "landing.duration"),
        ({"takeoff": {"duration": 0}}, "takeoff.duration"),
        ({"environment": {"wind": [1, 2]}}, "environment.wind"),
        ({"environment": {"wind": [1, 2, "x"]}}, "environment.wind[2]"),
        ({"environment": {"turbulence": {"seed": 1}}}, "environment.turbulence"),  # no mean wind to carry it
        ({"environment": {"wind": [3, 0, 0], "turbulence": {"intensity": -1}}}, "environment.turbulence.intensity"),
        ({"environment": {"gusts": 1}}, "environment.gusts"),
        ({"params": {"drag": [0.2, 0.2, 101]}}, "params.drag[2]"),
        ({"runs": 101}, "runs"),
        ({"runs": 100, "n_drones": 300, "duration": 30, "sample_rate": 100}, "runs"),  # over the work budget
        ({"environment": {"downwash": True}, "n_drones": 1001, "duration": 2}, "environment.downwash"),  # coupled drones
        ({"environment": {"air_density": 0.1}}, "environment.air_density"),
        ({"limits": {"safety_ellipsoid": [0.3, -1, 0.8]}}, "limits.safety_ellipsoid[1]"),
    ],
)
def test_422_names_the_field(patch, field):
    r = client.post("/api/simulate", content=json.dumps(dict(SMALL, **patch)), headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    detail = r.json()["detail"][0]
    assert detail["field"] == field
    assert detail["msg"]


def test_422_for_malformed_json_and_bad_options():
    r = client.post("/api/simulate", content="{nope", headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert client.post("/api/simulate?include=everything", json=SMALL).status_code == 422
    assert client.post("/api/simulate?output_rate=0", json=SMALL).status_code == 422
    above = client.post("/api/simulate?output_rate=1000", json=SMALL)  # above the sample rate: every sample
    assert above.status_code == 200 and len(above.json()["t"]) == 101
    assert client.post("/api/analyze", json={"controller": {"poles": {"x": [1, 2, 3, 4]}}}).status_code == 422
    assert client.post("/api/simulate", json=[1, 2]).status_code == 422


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
KEYS = ["n_drones", "formation", "track", "controller", "model", "start", "duration", "sample_rate", "params", "limits",
        "formation_changes", "takeoff", "landing"]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(KEYS), json_values, max_size=4), st.sampled_from(["/api/simulate", "/api/analyze"]))
def test_fuzz_never_5xx(patch, path):
    body = {**SMALL, "duration": 1.0, **patch}
    r = client.post(path, content=json.dumps(body, allow_nan=False), headers={"content-type": "application/json"})
    assert r.status_code in (200, 422), (r.status_code, r.text[:300])
    if r.status_code == 200:
        assert "NaN" not in r.text and "Infinity" not in r.text


PLANNED = dict(SMALL, duration=12.0, start={"kind": "below"}, takeoff={"duration": 3.0}, landing={"at": 8.0, "duration": 4.0},
               formation_changes=[{"at": 4.0, "duration": 3.0, "formation": {"shape": "line", "spacing": 1.0}}])  # fmt: skip


def test_simulate_reports_each_transition_as_the_core_does():
    r = client.post("/api/simulate", json=PLANNED)
    assert r.status_code == 200, r.text
    got = r.json()["metrics"]["transitions"]
    want = run(Scenario.from_dict(PLANNED)).metrics.transitions
    assert [t["kind"] for t in got] == ["takeoff", "change", "landing"]
    for g, w in zip(got, want, strict=True):
        assert g["min_separation"] == pytest.approx(w.min_separation) and g["pair"] == list(w.pair) and g["safe"] == w.safe


@pytest.mark.parametrize("fmt, member", [("crazyflie", "crazyflies.yaml"), ("skyc", "show.json"), ("skybrush-csv", "cf1.csv"),
                                         ("vviz", "show.vviz")])
def test_export_returns_a_zip_with_its_summary(fmt, member):
    import zipfile

    r = client.post(f"/api/export?format={fmt}&allow_unsafe=true", json=PLANNED)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/zip"
    z = zipfile.ZipFile(io.BytesIO(r.content))
    assert member in z.namelist()
    if fmt == "skybrush-csv":  # (Studio reads every member as a drone: the summary is asked for beside it)
        assert "summary.json" not in z.namelist()
        summary = client.post(f"/api/export/summary?format={fmt}&allow_unsafe=true", json=PLANNED).json()
    else:
        summary = json.loads(z.read("summary.json"))
    assert summary["format"] == fmt and summary["n_drones"] == 3 and summary["max_deviation"] <= 0.02
    assert summary["flight"]["status"] == "ok"
    assert float(r.headers["x-max-deviation"]) == pytest.approx(summary["max_deviation"], rel=1e-5)


def test_export_fits_a_room_and_names_bad_options():
    import zipfile

    r = client.post("/api/export?format=crazyflie&room=4,4,2&max_speed=0.5&allow_unsafe=true", json=PLANNED)
    fit = json.loads(zipfile.ZipFile(io.BytesIO(r.content)).read("summary.json"))["fit"]
    assert fit["room"] == [4.0, 4.0, 2.0] and fit["scale"] < 1
    bad = [("format=px4", "format"), ("", "format"), ("format=skyc&room=4,4", "room"), ("format=skyc&room=4,a,2", "room"),
           ("format=skyc&room=4,-1,2", "room[1]"), ("format=skyc&room=4,0,2", "room[1]"),
           ("format=skyc&room=4,10001,2", "room[1]"), ("format=skyc&room=1e2,4,2", "room"), ("format=skyc&room=", "room"),
           ("format=crazyflie&pieces=32", "pieces"),
           ("format=crazyflie&pieces=1", "pieces"), ("format=crazyflie&pieces=91", "pieces"),
           ("format=crazyflie&encoding=bezier", "encoding"),
           ("format=skyc&max_speed=0", "max_speed")]
    for query, field in bad:
        r = client.post(f"/api/export?{query}", json=PLANNED)
        assert r.status_code == 422, (query, r.text)
        detail = r.json()["detail"][0]
        assert detail["field"] == field and detail["loc"][0] == "query", (query, detail)
    r = client.post("/api/export?format=skyc&allow_unsafe=true", json=dict(PLANNED, landing={"at": 5.0, "duration": 1.0}))
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "landing.at"


def test_change_search_matches_the_core_and_names_a_bad_index():
    from quadcore.tune import shortest_safe_change

    change = {"at": 2.0, "duration": 3.0, "formation": {"shape": "line", "spacing": 1.5}}
    body = dict(SMALL, duration=8.0, start={"kind": "reference"}, formation_changes=[change])
    r = client.post("/api/change-search?index=0&time_limit=10", json=body)
    assert r.status_code == 200, r.text
    got = r.json()
    want = shortest_safe_change(Scenario.from_dict(body), 0, time_limit=10)
    assert got["duration"] == pytest.approx(want.duration) and got["binding"] == list(want.binding)
    assert got["scenario"]["formation_changes"][0]["duration"] == pytest.approx(want.duration)
    assert got["window"] == [2.0, 8.0]
    r = client.post("/api/change-search?index=1", json=body)
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "index"


def test_runs_report_their_spread_as_the_core_does():
    body = dict(SMALL, runs=5, params={"drag": [0.25, 0.25, 0.25]},
                environment={"wind": [3.0, 1.0, 0.0], "turbulence": {"intensity": 1.0, "length_scale": 10.0, "seed": 2}})
    r = client.post("/api/simulate", json=body)
    assert r.status_code == 200, r.text
    j = r.json()
    f = run(Scenario.from_dict(body))
    s = j["spread"]
    assert s["runs"] == 5 and s["seeds"] == [2, 3, 4, 5, 6]
    np.testing.assert_allclose(s["min_separation"], f.spread.min_separation, rtol=1e-12)
    np.testing.assert_allclose(j["error_percentiles"], f.spread.error_percentiles, rtol=1e-12)
    np.testing.assert_allclose(j["positions"], f.result.positions, rtol=0, atol=1e-12)  # run 0: the seed's flight
    assert len(j["spread_t"]) == len(j["error_percentiles"]) and "error_percentiles" in j["shapes"]
    assert client.post("/api/simulate", json=SMALL).json()["spread"] is None
    assert "air" in client.get("/api/catalog").json()


def test_downwash_and_the_ellipsoid_reach_the_json():
    body = dict(SMALL, formation={"shape": "heights", "spacing": 0.1, "height_step": 0.4, "lag": 0.0},
                params={"drag": [0.25, 0.25, 0.25]}, environment={"downwash": True}, limits={"safety_ellipsoid": [0.3, 0.3, 0.8]})
    r = client.post("/api/simulate", json=body)
    assert r.status_code == 200, r.text
    data = r.json()
    wake = np.array(data["wake_speeds"])
    assert wake.shape == (len(data["t"]), data["n_drones"]) and wake.max() > 0.5 and "wake_speeds" in data["shapes"]
    m = data["metrics"]
    assert m["limits"]["safety_ellipsoid"] == [0.3, 0.3, 0.8] and 0 < m["min_clearance"] < 1 and len(m["clearance_pair"]) == 2
    assert any(w["code"] == "separation" and "above" in w["message"] for w in data["warnings"])
    plain = client.post("/api/simulate", json=SMALL).json()
    assert "wake_speeds" not in plain and plain["metrics"]["min_clearance"] is None


def test_a_tune_at_the_smallest_time_limit_answers_with_what_it_found():
    # once a 500 (a KeyError) when the limit stopped the scan before the top of its bracket;
    # tests/test_controller_design.py stops the search at every trial in turn
    body = json.loads((SCENARIOS.parent / "tests" / "data" / "v21_below_no_takeoff.json").read_text())
    r = client.post("/api/tune?time_limit=0.1", json=body)
    assert r.status_code == 200, r.text
    got = r.json()
    assert got["message"] and (got["pole_scale"] is None or got["scenario"]["controller"]["pole_scale"] == got["pole_scale"])


def test_a_search_counts_its_wait_for_the_compiler_and_keeps_its_time_limit(monkeypatch):
    """On a first start a search waits for the warm-up's loop: the wait counts against time_limit,
    the answer says so, and no search runs past its limit by more than a second."""
    import threading
    import time

    from app import warmup

    monkeypatch.setattr(warmup, "_thread", threading.current_thread())
    monkeypatch.setattr(warmup, "_state", {"nonlinear loop": "preparing", "linear loop": "ready", "flight measures": "ready"})
    monkeypatch.setattr(warmup, "_since", {"nonlinear loop": time.perf_counter()})
    timer = threading.Timer(1.0, lambda: warmup._state.__setitem__("nonlinear loop", "ready"))
    timer.start()
    body = json.loads((SCENARIOS.parent / "tests" / "data" / "v21_below_no_takeoff.json").read_text())
    t0 = time.perf_counter()
    r = client.post("/api/tune?time_limit=2", json=body)
    took = time.perf_counter() - t0
    timer.join()
    assert r.status_code == 200, r.text
    got = r.json()
    assert "waiting for the simulator" in got["message"] and got["elapsed"] >= 1.0
    assert took <= 2 + 1.0, took
    # trials of about a third of a second each (500 drones, 30 s): the search stops within one of its limit
    big = dict(body, n_drones=500, formation={"shape": "v", "spacing": 0.6, "lag": 0.05}, track={"kind": "line", "speed": 1.0, "height": 3})
    for route in ("/api/tune?time_limit=1.5",):
        t0 = time.perf_counter()
        r = client.post(route, json=big)
        took = time.perf_counter() - t0
        assert r.status_code == 200, r.text
        assert took <= 1.5 + 1.0 and len(r.json()["trials"]) >= 1, (took, len(r.json()["trials"]))


def test_simulate_on_fig14_names_the_plans_own_meeting_and_the_default_plan_keeps_apart():
    body = json.loads((SCENARIOS / "fig14_viviani_v21.json").read_text())
    r = client.post("/api/simulate?output_rate=10", json=body)
    assert r.status_code == 200, r.text
    got = r.json()
    plan = [w for w in got["warnings"] if w["code"] == "plan_separation"]
    m = got["metrics"]
    assert len(plan) == 1 and m["plan_breaks"] and m["planned_min_separation"] < 0.5
    assert sorted(plan[0]["drones"]) == sorted(m["planned_separation_pair"])
    assert f"t = {m['planned_separation_time']:.2f} s" in plan[0]["message"] and "no controller can fix that" in plan[0]["message"]
    default = client.post("/api/simulate?output_rate=10", json=json.loads((SCENARIOS / "designer_default.json").read_text())).json()
    assert not default["metrics"]["plan_breaks"] and default["warnings"] == []
    assert default["metrics"]["planned_min_separation"] > 0.5


def test_the_docs_example_is_small_enough_to_try_and_flies_clean():
    spec = client.get("/openapi.json").json()
    body = spec["paths"]["/api/simulate"]["post"]["requestBody"]["content"]["application/json"]["example"]
    r = client.post("/api/simulate", json=body)
    assert r.status_code == 200 and len(r.content) < 1_000_000, len(r.content)  # (the designer's first design: 12.8 MB once)
    assert r.json()["warnings"] == []
    change = spec["paths"]["/api/change-search"]["post"]["requestBody"]["content"]["application/json"]["example"]
    assert change["formation_changes"]


@pytest.mark.skipif(not hasattr(os, "getpriority"), reason="POSIX priorities")
def test_the_warmup_yields_the_cores_once_the_first_picture_is_compiled():
    """``serve``'s compiling child runs at the server's priority until what the designer's first
    picture needs is ready, then at the lowest (the linear loop and the wakes compile behind the
    server's flights and the browser); a child that compiles none of it keeps its priority."""
    import subprocess
    import sys
    import time

    from app import warmup

    def child(*names: str) -> tuple[list[str], int]:
        """The items a child reports and its priority once it has ended (kept while unreaped)."""
        proc = subprocess.Popen([sys.executable, "-m", "app.warmup", *names], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        lines = [line.split("\t")[0] for line in proc.stdout]  # (it closes its output when it ends)
        time.sleep(0.2)
        nice = os.getpriority(os.PRIO_PROCESS, proc.pid)  # (a zombie keeps its priority until reaped)
        proc.stdin.close()
        proc.wait(30)
        return lines, nice

    own = os.getpriority(os.PRIO_PROCESS, 0)
    assert warmup.FIRST_PICTURE == tuple(name for name, _ in warmup.ITEMS[:2]) == ("nonlinear loop", "flight measures")
    assert child("flight measures", "wakes") == (["flight measures", "wakes"], 19)
    assert child("wakes") == (["wakes"], own)
