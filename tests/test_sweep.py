"""Design sweeps: enumeration, validation, rows equal to single runs, tables, cancellation, and a
real loopback Dask cluster (scheduler and two worker processes) that loses a worker mid-sweep."""

import itertools
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from conftest import ROOT, SCENARIOS, wait_until
from quadcore import InputError, Scenario, run
from quadcore.sweep import COLUMNS, MAX_FLIGHTS, Engine, Sweep, SweepTable, design_scenario, designs, result_row, run_sweep, sweepable

FIG09 = json.loads((SCENARIOS / "fig09_circle_v3.json").read_text())
FIG14 = json.loads((SCENARIOS / "fig14_viviani_v21.json").read_text())
SHORT = {**FIG09, "duration": 8.0, "sample_rate": 50.0}


@pytest.fixture(scope="module")
def engine():
    e = Engine(threads=2)
    yield e
    e.close()


def same(a, b):
    """Equal, NaN equal to NaN (the rows hold NaN where a metric does not exist)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


# --- enumeration ---------------------------------------------------------------------------------
def test_grid_is_the_cartesian_product_first_field_slowest():
    sw = Sweep.from_dict({"base": SHORT, "vary": [
        {"path": "formation.spacing", "min": 0.5, "max": 1.5, "count": 3},
        {"path": "controller.pole_scale", "min": 0.5, "max": 2.0, "count": 3, "scale": "log"},
        {"path": "n_drones", "values": [3, 5]}]})  # fmt: skip
    d = designs(sw)
    expected = list(itertools.product([0.5, 1.0, 1.5], np.geomspace(0.5, 2.0, 3), [3, 5]))
    assert sw.n_designs == 18 and d.shape == (18, 3)
    np.testing.assert_allclose(d, np.array(expected), rtol=0, atol=1e-15)
    assert d[1, 2] == 5 and d[2, 1] == pytest.approx(1.0)  # the last field varies fastest


def test_integer_range_on_a_grid_takes_the_distinct_integers():
    sw = Sweep.from_dict({"base": SHORT, "vary": [{"path": "n_drones", "min": 2.5, "max": 7.2, "count": 12}]})
    assert designs(sw)[:, 0].tolist() == [3, 4, 5, 6, 7]
    assert design_scenario(sw, 2).n_drones == 5


def test_random_draws_are_seeded_in_range_and_uniform_on_their_scale():
    spec = {"base": SHORT, "mode": "random", "samples": 4000, "seed": 7, "vary": [
        {"path": "formation.spacing", "min": 0.5, "max": 1.5},
        {"path": "controller.pole_scale", "min": 0.25, "max": 4.0, "scale": "log"},
        {"path": "n_drones", "min": 2, "max": 6},
        {"path": "formation.lag", "values": [0.0, 0.5, 1.0]}]}  # fmt: skip
    d = designs(Sweep.from_dict(spec))
    assert d.shape == (4000, 4)
    np.testing.assert_array_equal(d, designs(Sweep.from_dict(spec)))  # reproducible
    assert not np.array_equal(d, designs(Sweep.from_dict({**spec, "seed": 8})))
    rng = np.random.default_rng(7)  # the documented draws, in order
    np.testing.assert_array_equal(d[:, 0], rng.uniform(0.5, 1.5, 4000))
    np.testing.assert_array_equal(d[:, 1], np.exp(rng.uniform(math.log(0.25), math.log(4.0), 4000)))
    assert d[:, 0].min() >= 0.5 and d[:, 0].max() <= 1.5
    # uniform in the logarithm: a Kolmogorov–Smirnov test against U(ln 0.25, ln 4) (fixed seed: deterministic)
    assert stats.kstest(np.log(d[:, 1]), stats.uniform(math.log(0.25), math.log(16.0)).cdf).pvalue > 0.01
    assert stats.kstest(d[:, 1], stats.uniform(0.25, 3.75).cdf).pvalue < 1e-6  # and not uniform in the value
    assert set(d[:, 2]) == {2, 3, 4, 5, 6} and set(d[:, 3]) == {0.0, 0.5, 1.0}
    counts = np.bincount(d[:, 2].astype(int))[2:]
    assert stats.chisquare(counts).pvalue > 0.01  # each integer equally likely


# --- validation -----------------------------------------------------------------------------------
@pytest.mark.parametrize("vary, mode, field, words", [
    ([{"path": "formation.spcing", "min": 0, "max": 1}], "grid", "vary[0].path", "formation.spacing"),
    ([{"path": "sample_rate", "values": ["fast"]}], "grid", "vary[0].values[0]", "must be a number"),
    ([{"path": "formation.spacing", "min": 0.1, "max": 500}], "grid", "vary[0].max", "[-50, 50] m"),
    ([{"path": "formation.spacing", "values": [0.5, -100]}], "grid", "vary[0].values[1]", "must be in"),
    ([{"path": "formation.spacing", "min": 2, "max": 1}], "grid", "vary[0].max", "≥ min"),
    ([{"path": "formation.spacing", "min": 0, "max": 1, "scale": "log"}], "grid", "vary[0].min", "log"),
    ([{"path": "formation.spacing", "min": 0.1}], "grid", "vary[0].max", "both min and max"),
    ([{"path": "formation.spacing", "values": [1], "min": 0}], "grid", "vary[0].values", "not both"),
    ([{"path": "track.climb_rate", "min": 0.1, "max": 1}], "grid", "vary[0].path", "'circle' track has no"),
    ([{"path": "n_drones", "min": 3.2, "max": 3.8}], "grid", "vary[0].max", "integer"),
    ([{"path": "controller.pole_scale", "min": 0.5, "max": 2, "count": 400},
      {"path": "formation.lag", "min": 0, "max": 1, "count": 400}], "grid", "vary", f"at most {MAX_FLIGHTS:,}"),
    ([{"path": "duration", "min": 500, "max": 600, "count": 1000}, {"path": "n_drones", "values": [400]}], "grid", "vary", "drone-samples"),
    ([{"path": "formation.spacing", "min": 0, "max": 1, "cout": 3}], "grid", "vary[0].cout", "unknown field"),
    ([], "grid", "vary", "1 to 8"),
    ([{"path": "formation.spacing", "min": 0, "max": 1}], "grd", "mode", "allowed"),
])  # fmt: skip
def test_bad_sweeps_are_refused_naming_the_field(vary, mode, field, words):
    with pytest.raises(InputError) as e:
        Sweep.from_dict({"base": SHORT, "vary": vary, "mode": mode})
    assert e.value.field == field and words in e.value.message, str(e.value)


def test_a_bad_base_names_its_field_under_base():
    with pytest.raises(InputError) as e:
        Sweep.from_dict({"base": {**SHORT, "n_drones": 0}, "vary": [{"path": "formation.lag", "values": [0.5]}]})
    assert e.value.field == "base.n_drones"


def test_every_number_choice_and_switch_is_sweepable_with_its_range():
    paths = sweepable()
    assert {"formation.spacing", "controller.pole_scale", "n_drones", "params.m", "track.radius", "limits.safety_distance"} <= set(paths)
    assert {"model", "controller.feedforward", "controller.integral", "formation.shape"} <= set(paths)
    assert "track.kind" not in paths and "description" not in paths and "formation.offsets" not in paths
    assert paths["model"]["choices"] == ["linear", "nonlinear"] and paths["controller.integral"]["type"] == "boolean"
    assert paths["formation.spacing"]["unit"] == "m" and paths["formation.spacing"]["max"] == 50.0


def test_a_vectors_components_are_swept_one_by_one_from_its_default_or_the_bases_value():
    paths = sweepable()
    assert {"environment.wind.x", "environment.wind.y", "environment.wind.z", "params.drag.x"} <= set(paths)
    assert paths["environment.wind.z"]["unit"] == "m/s" and (paths["environment.wind.z"]["min"], paths["environment.wind.z"]["max"]) == (-30, 30)
    assert "limits.safety_ellipsoid.rx" not in paths  # (absent means the sphere: no component to vary)
    sw = Sweep.from_dict({"base": SHORT, "vary": [{"path": "environment.wind.y", "values": [0.0, -4.0]}]})
    assert [design_scenario(sw, i).environment.wind for i in range(2)] == [(0.0, 0.0, 0.0), (0.0, -4.0, 0.0)]
    windy = {**SHORT, "environment": {"wind": [1.0, 2.0, 0.5]}}
    sw = Sweep.from_dict({"base": windy, "vary": [{"path": "environment.wind.x", "values": [3.0]}]})
    assert design_scenario(sw, 0).environment.wind == (3.0, 2.0, 0.5)  # the other components kept
    with pytest.raises(InputError) as e:
        Sweep.from_dict({"base": SHORT, "vary": [{"path": "environment.wind.x", "values": [31.0]}]})
    assert e.value.field == "vary[0].values[0]" and "[-30, 30] m/s" in e.value.message


# --- rows ---------------------------------------------------------------------------------------
def test_a_sweeps_row_equals_a_single_run_of_that_design(engine):
    sw = Sweep.from_dict({"base": {**FIG14, "duration": 12.0}, "vary": [
        {"path": "formation.spacing", "values": [0.4, 1.2]},
        {"path": "controller.pole_scale", "values": [0.7, 1.0, 4.0]}]})  # fmt: skip  (4x diverges)
    table = run_sweep(sw, engine=engine)
    assert table.status == "done" and [r["design"] for r in table.rows] == list(range(6))
    statuses = set()
    for row in table.rows:
        sc = design_scenario(sw, row["design"])
        assert sc.formation.spacing == row["formation.spacing"] and sc.controller.pole_scale == row["controller.pole_scale"]
        alone = run(sc)
        expected = result_row(alone, sw.max_saturation)
        for col in COLUMNS:
            if col != "design":
                assert same(row[col], expected[col]), (row["design"], col, row[col], expected[col])
        m = alone.metrics  # and the row says what the flight's own metrics say
        assert row["min_separation"] == m.min_separation and row["max_tilt"] == m.max_tilt
        assert row["steady_error"] == m.steady_error and row["saturated_fraction"] == m.saturated_fraction
        statuses.add(row["status"])
    assert statuses == {"ok", "diverged"}


def test_a_wind_sweeps_rows_are_the_single_flights_in_that_wind(engine):
    base = {**SHORT, "params": {"drag": [0.25, 0.25, 0.25]}}
    sw = Sweep.from_dict({"base": base, "vary": [{"path": "environment.wind.x", "values": [0.0, 6.0]}]})
    table = run_sweep(sw, engine=engine)
    for row in table.rows:
        alone = run(Scenario.from_dict({**base, "environment": {"wind": [row["environment.wind.x"], 0.0, 0.0]}}))
        assert row["steady_error"] == alone.metrics.steady_error and row["max_tilt"] == alone.metrics.max_tilt
    calm, windy = table.rows
    assert windy["max_tilt"] > calm["max_tilt"]  # leaning into 6 m/s of wind


def test_the_linear_model_and_an_invalid_design_in_one_sweep(engine):
    base = {**SHORT, "model": "linear", "n_drones": 4, "start": {"kind": "positions", "positions": [[0, 0, 0]] * 4}}
    sw = Sweep.from_dict({"base": base, "vary": [{"path": "n_drones", "values": [4, 5]}]})
    table = run_sweep(sw, engine=engine)
    ok, bad = table.rows
    assert ok["status"] == "ok" and ok["steady_error"] == run(design_scenario(sw, 0)).metrics.steady_error
    assert bad["status"] == "invalid" and "start.positions" in bad["message"] and not bad["safe"]
    assert math.isnan(bad["max_tilt"])


def test_tables_pandas_reads_csv_and_parquet(engine, tmp_path):
    sw = Sweep.from_dict({"base": SHORT, "vary": [{"path": "formation.spacing", "values": [0.05, 1.0]},
                                                  {"path": "n_drones", "values": [1, 3]}]})  # fmt: skip
    table = run_sweep(sw, engine=engine)
    for name in ("t.csv", "t.parquet", "t.json"):
        table.write(str(tmp_path / name))
    floats = [c for c in table.columns if table.column(c).dtype.kind == "f"]
    a = pd.read_csv(tmp_path / "t.csv", keep_default_na=False, na_values={c: [""] for c in floats})  # "" is NaN in a number column
    b = pd.read_parquet(tmp_path / "t.parquet")
    c = json.loads((tmp_path / "t.json").read_text())
    assert list(a.columns) == list(b.columns) == table.columns == c["columns"]
    assert b["n_drones"].dtype == np.int64 and b["safe"].dtype == bool and b["min_separation_i"].dtype == np.int64
    for col in table.columns:
        want = table.column(col)
        if want.dtype.kind == "f":
            np.testing.assert_array_equal(a[col].to_numpy(float), want)  # CSV keeps every digit (repr)
            np.testing.assert_array_equal(b[col].to_numpy(float), want)
        else:
            assert a[col].tolist() == b[col].tolist() == want.tolist(), col
    one = b[b["n_drones"] == 1]
    assert one["min_separation"].isna().all() and (one["min_separation_i"] == -1).all()  # one drone has no pair
    close = b[(b["n_drones"] == 3) & (b["formation.spacing"] == 0.05)].iloc[0]
    assert not close["safe"] and "separation" in close["broken"]
    assert c["rows"][0]["diverged_at"] is None  # NaN is null in JSON


# --- cancellation -----------------------------------------------------------------------------------
def test_cancel_stops_the_work(engine):
    sw = Sweep.from_dict({"base": FIG14, "vary": [{"path": "controller.pole_scale", "min": 0.5, "max": 1.5, "count": 2000}]})
    cancel = threading.Event()
    seen = []

    def progress(p):
        seen.append(p.done)
        cancel.set()  # after the first block

    t0 = time.perf_counter()
    table = run_sweep(sw, engine=engine, progress=progress, cancel=cancel)
    took = time.perf_counter() - t0
    assert table.status == "cancelled" and 0 < len(table.rows) < 2000 and table.total == 2000
    assert [r["design"] for r in table.rows] == sorted(r["design"] for r in table.rows)
    client = engine.client()
    assert wait_until(lambda: not any(client.processing().values()), 5.0)  # nothing left running on the cluster
    assert took < 0.25 * 2000 * 0.012  # far less than flying all 2000 designs (≈ 12 ms each here)


def test_time_limit_stops_the_sweep_with_the_rows_done(engine):
    sw = Sweep.from_dict({"base": FIG14, "vary": [{"path": "controller.pole_scale", "min": 0.5, "max": 1.5, "count": 2000}]})
    table = run_sweep(sw, engine=engine, time_limit=0.3)
    assert table.status == "timed_out" and len(table.rows) < 2000


# --- a real cluster on loopback -----------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def cluster(tmp_path):
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]  # fmt: skip
    address = f"tcp://127.0.0.1:{port}"
    workers = []
    try:
        assert wait_until(lambda: _listening(port), 30), "the scheduler did not start"
        for i in range(2):
            w = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny",
                                  "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{i}"], env=env, cwd=tmp_path,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
            procs.append(w)
            workers.append(w)
        yield address, workers
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_a_loopback_cluster_that_loses_a_worker_mid_sweep_loses_no_row(cluster, engine):
    address, workers = cluster
    eng = Engine(scheduler=address)
    try:
        client = eng.client()
        assert wait_until(lambda: len(client.scheduler_info()["workers"]) == 2, 60), "the workers did not join"
        sw = Sweep.from_dict({"base": {**FIG14, "duration": 20.0}, "vary": [
            {"path": "formation.spacing", "min": 0.4, "max": 1.4, "count": 20},
            {"path": "controller.pole_scale", "min": 0.6, "max": 1.6, "count": 15}]})  # fmt: skip
        killed = {}

        def progress(p):
            if not killed and p.done >= 30:  # mid-sweep: a worker dies without a word (SIGKILL, no nanny)
                killed["at"] = p.done
                os.kill(workers[0].pid, signal.SIGKILL)

        table = run_sweep(sw, engine=eng, progress=progress)
        assert killed and killed["at"] < 300, "the worker was not killed mid-sweep"
        assert workers[0].wait(10) == -signal.SIGKILL
        assert len(client.scheduler_info()["workers"]) == 1
        assert table.status == "done" and [r["design"] for r in table.rows] == list(range(300))  # every row, once
        assert "tcp://127.0.0.1" in table.engine
        # and the rows the cluster's processes flew are the rows this process flies
        for i in (0, 137, 299):
            want = result_row(run(design_scenario(sw, i)), sw.max_saturation)
            assert all(same(table.rows[i][c], want[c]) for c in COLUMNS if c != "design")
    finally:
        eng.close()


def test_the_embedded_engine_listens_on_loopback_only():
    import psutil  # (a dependency of distributed)

    def listening():
        return {c.laddr for c in psutil.Process().net_connections(kind="inet") if c.status == psutil.CONN_LISTEN}

    before = listening()
    eng = Engine(threads=1)
    try:
        eng.client()
        new = listening() - before
        assert new and all(a.ip == "127.0.0.1" for a in new), new
    finally:
        eng.close()


def test_the_environment_variable_names_the_cluster(monkeypatch):
    monkeypatch.setenv("FORMATION_DESIGNER_SCHEDULER", "tcp://127.0.0.1:9")
    eng = Engine(connect_timeout=1.0)
    assert eng.address == "tcp://127.0.0.1:9"
    with pytest.raises(InputError) as e:  # nothing listens there: a clear error, not a hang
        eng.client()
    assert e.value.field == "scheduler" and "127.0.0.1:9" in e.value.message


# --- the command line -----------------------------------------------------------------------------------
CLI = [sys.executable, "-m", "app.cli"]


def test_cli_sweep_writes_parquet_with_progress(tmp_path):
    (tmp_path / "base.json").write_text(json.dumps(SHORT))
    spec = {"base": "base.json", "vary": [{"path": "formation.spacing", "min": 0.2, "max": 1.0, "count": 5}]}
    (tmp_path / "s.json").write_text(json.dumps(spec))
    out = tmp_path / "t.parquet"
    p = subprocess.run([*CLI, "sweep", str(tmp_path / "s.json"), "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "5/5 designs" in p.stderr and "safe:" in p.stdout and "designs/s" in p.stdout
    assert "distributed" not in p.stderr  # the embedded engine's own log stays quiet
    t = pd.read_parquet(out)
    assert t["formation.spacing"].tolist() == [0.2, 0.4, 0.6, 0.8, 1.0]
    sc = Scenario.from_dict({**SHORT, "formation": {**SHORT["formation"], "spacing": 0.6}})
    assert t["min_separation"][2] == run(sc).metrics.min_separation


def test_cli_sweep_refuses_bad_input_naming_the_field(tmp_path):
    (tmp_path / "s.json").write_text(json.dumps({"base": "fig09_circle_v3", "vary": [{"path": "formation.spacing", "min": 0, "max": 1e3}]}))
    p = subprocess.run([*CLI, "sweep", str(tmp_path / "s.json")], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "vary[0].max" in p.stderr and "[-50, 50] m" in p.stderr
    p = subprocess.run([*CLI, "sweep", str(tmp_path / "s.json"), "--out", "t.xlsx"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "--out" in p.stderr


def test_the_example_sweeps_load_and_the_readme_shows_the_first():
    from app.cli import _load_sweep

    files = sorted((ROOT / "sweeps").glob("*.json"))
    assert len(files) >= 2
    for f in files:
        sw = _load_sweep(str(f))  # its base by a shipped scenario's name
        assert sw.n_designs in (200, 400)
    readme = (ROOT / "README.md").read_text()
    shown = readme.split("`sweeps/fig14_spacing_pole_scale.json`:")[1].split("```json")[1].split("```")[0]
    assert json.loads(shown) == json.loads((ROOT / "sweeps" / "fig14_spacing_pole_scale.json").read_text())


def test_choices_and_switches_are_swept_by_their_values(engine, tmp_path):
    """feedforward × model × integral: each row is that design's single run; on the nonlinear
    model the flat feedforward's steady error is far below the hover one's (issue 9's result)."""
    base = {**FIG09, "duration": 30.0, "start": {"kind": "reference"}}
    sw = Sweep.from_dict({"base": base, "vary": [{"path": "controller.feedforward", "values": ["hover", "flat"]},
                                                 {"path": "model", "values": ["linear", "nonlinear"]},
                                                 {"path": "controller.integral", "values": [False, True]}]})  # fmt: skip
    table = run_sweep(sw, engine=engine)
    assert len(table.rows) == 8
    for row in table.rows:
        sc = design_scenario(sw, row["design"])
        assert (sc.controller.feedforward, sc.model.value, sc.controller.integral) == (
            row["controller.feedforward"], row["model"], row["controller.integral"])
        want = result_row(run(sc), sw.max_saturation)
        assert all(same(row[c], want[c]) for c in COLUMNS if c != "design")
    by = {(r["controller.feedforward"], r["model"], r["controller.integral"]): r for r in table.rows}
    assert by["flat", "nonlinear", False]["steady_error"] < 1e-3 * by["hover", "nonlinear", False]["steady_error"]
    assert by["flat", "linear", False]["steady_error"] == by["hover", "linear", False]["steady_error"]  # linear: the same law
    table.write(str(tmp_path / "t.parquet"))
    t = pd.read_parquet(tmp_path / "t.parquet")
    assert t["controller.integral"].dtype == bool and t["model"].tolist()[:2] == ["linear", "linear"]
    rnd = designs(Sweep.from_dict({"base": base, "mode": "random", "samples": 50, "seed": 3,
                                   "vary": [{"path": "model", "values": ["linear", "nonlinear"]}]}))  # fmt: skip
    assert set(rnd[:, 0]) == {"linear", "nonlinear"}


@pytest.mark.parametrize("vary, field, words", [
    ({"path": "controller.feedforward", "min": 0, "max": 1}, "vary[0].values", "give its values"),
    ({"path": "controller.feedforward", "values": ["hover", "flt"]}, "vary[0].values[1]", "allowed"),
    ({"path": "controller.integral", "values": [1]}, "vary[0].values[0]", "true or false"),
    ({"path": "formation.spacing", "values": ["wide"]}, "vary[0].values[0]", "must be a number"),
    ({"path": "track.kind", "values": ["line"]}, "vary[0].path", "not a field a sweep can vary"),
])  # fmt: skip
def test_choice_values_are_checked_naming_the_entry(vary, field, words):
    with pytest.raises(InputError) as e:
        Sweep.from_dict({"base": SHORT, "vary": [vary]})
    assert e.value.field == field and words in e.value.message, str(e.value)


def test_the_best_safe_design_settles_soonest_then_has_the_smallest_steady_error():
    nan = math.nan
    rows = [{"design": 0, "safe": True, "settling_time": nan, "steady_error": 0.001},
            {"design": 1, "safe": False, "settling_time": 1.0, "steady_error": 0.0},
            {"design": 2, "safe": True, "settling_time": 9.0, "steady_error": 0.5},
            {"design": 3, "safe": True, "settling_time": 9.0, "steady_error": 0.2},
            {"design": 4, "safe": True, "settling_time": 12.0, "steady_error": 0.0}]  # fmt: skip
    assert SweepTable(("x",), rows).best_safe()["design"] == 3
    assert SweepTable(("x",), [rows[0], rows[1]]).best_safe()["design"] == 0  # none settles: the smallest error
    assert SweepTable(("x",), [rows[1]]).best_safe() is None


def test_blocks_cover_every_design_once_and_keep_to_their_size():
    from quadcore.sweep import CHUNK_DRONE_SAMPLES, TASKS_PER_THREAD, chunks

    for base, count in ((FIG14, 400), (SHORT, 7), (FIG14, 1)):
        sw = Sweep.from_dict({"base": base, "vary": [{"path": "formation.lag", "min": 0, "max": 1, "count": count}]})
        for threads in (1, 2, 16):
            blocks = chunks(sw, threads)
            assert [i for a, b in blocks for i in range(a, b)] == list(range(sw.n_designs))  # each once, in order
            per_design = sw.drone_samples() / sw.n_designs
            assert all((b - a) * per_design <= max(CHUNK_DRONE_SAMPLES, per_design) for a, b in blocks)
            assert len(blocks) >= min(sw.n_designs, TASKS_PER_THREAD * threads)  # the load evens out


# --- long sweeps survive being killed -------------------------------------------------------------
def _rows_in(path):
    """The designs a table file (and a Parquet table's journal beside it) holds now."""
    designs = set()
    for f, read in ((path, pd.read_parquet if str(path).endswith(".parquet") else pd.read_csv), (f"{path}.rows.csv", pd.read_csv)):
        try:
            designs |= set(read(f)["design"].tolist())
        except (OSError, ValueError, KeyError):  # not there (yet), or being replaced
            pass
    return len(designs)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_cli_sweep_killed_at_a_random_row_resumes_to_the_uninterrupted_table(tmp_path, suffix):
    import random

    base = {**FIG14, "duration": 20.0}
    spec = {"base": base, "vary": [{"path": "formation.spacing", "min": 0.3, "max": 1.2, "count": 12},
                                   {"path": "controller.pole_scale", "min": 0.6, "max": 1.4, "count": 5}]}  # fmt: skip
    (tmp_path / "s.json").write_text(json.dumps(spec))
    whole, cut = tmp_path / f"whole{suffix}", tmp_path / f"cut{suffix}"
    args = [*CLI, "sweep", str(tmp_path / "s.json"), "--quiet", "--threads", "2"]
    p = subprocess.run([*args, "--out", str(whole)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    n = 60
    target = random.Random().randint(1, n - 15)  # a random row (the last blocks may finish together)
    proc = subprocess.Popen([*args, "--out", str(cut)], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert wait_until(lambda: _rows_in(cut) >= target or proc.poll() is not None, 240)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(30)
    had = _rows_in(cut)
    assert proc.returncode == -signal.SIGKILL and target <= had < n, (target, had)  # killed mid-sweep
    p = subprocess.run([*args, "--out", str(cut), "--resume"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert f"resuming: {had} of {n} designs already in" in p.stderr
    read = (lambda f: pd.read_parquet(f)) if suffix == ".parquet" else (lambda f: pd.read_csv(f, keep_default_na=False, na_values=[""]))
    a, b = read(whole), read(cut)
    assert b["design"].tolist() == list(range(n))  # every design once, in order
    pd.testing.assert_frame_equal(a, b)  # the same rows, bit for bit
    assert not (tmp_path / f"cut{suffix}.rows.csv").exists()  # the journal goes once the table holds its rows


def test_a_csv_line_cut_short_by_a_kill_is_flown_again(engine, tmp_path):
    from quadcore.sweep import TableFile, read_rows

    sweep = Sweep.from_dict({"base": SHORT, "vary": [{"path": "formation.spacing", "values": [0.4, 0.6, 0.8, 1.0]}]})
    whole = run_sweep(sweep, engine=engine)
    path = tmp_path / "t.csv"
    text = whole.to_csv()
    path.write_text(text[: text.rindex("\n", 0, len(text) - 1) + 9])  # three rows and a few bytes of the fourth
    kept = read_rows(str(path), sweep)
    assert [r["design"] for r in kept] == [0, 1, 2]
    out = TableFile(str(path), sweep, resume=True)
    t = run_sweep(sweep, engine=engine, done_rows=list(out.rows), on_rows=out.add)
    out.finish(t)
    assert path.read_text() == text  # whole again, the fourth row flown once
    assert all(same(x[c], y[c]) for x, y in zip(read_rows(str(path), sweep), whole.rows, strict=True) for c in whole.columns)


def test_resume_refuses_another_sweeps_table_naming_the_flag(engine, tmp_path):
    from quadcore.sweep import TableFile

    a = Sweep.from_dict({"base": SHORT, "vary": [{"path": "formation.spacing", "values": [0.4, 0.6]}]})
    b = Sweep.from_dict({"base": SHORT, "vary": [{"path": "formation.spacing", "values": [0.5, 0.7]}]})
    c = Sweep.from_dict({"base": SHORT, "vary": [{"path": "controller.pole_scale", "values": [1.0, 1.2]}]})
    path = tmp_path / "t.csv"
    run_sweep(a, engine=engine).write(str(path))
    with pytest.raises(InputError) as e:
        TableFile(str(path), b, resume=True)
    assert e.value.field == "--resume" and "design 0 is not this sweep's" in e.value.message
    with pytest.raises(InputError) as e:
        TableFile(str(path), c, resume=True)
    assert e.value.field == "--resume" and "columns" in e.value.message


def test_a_parquet_tables_journal_holds_the_rows_between_its_writes(engine, tmp_path, monkeypatch):
    from quadcore.sweep import TableFile, read_rows

    sweep = Sweep.from_dict({"base": SHORT, "vary": [{"path": "formation.spacing", "values": [0.4, 0.6, 0.8, 1.0]}]})
    whole = run_sweep(sweep, engine=engine)
    path = tmp_path / "t.parquet"
    out = TableFile(str(path), sweep)
    monkeypatch.setattr(TableFile, "SHARE", 1e-9)  # writing the table now "costs" too much: the journal takes the rows
    out.add(whole.rows[:1])
    out.add(whole.rows[1:3])
    assert len(pd.read_parquet(path)) == 0 and len(pd.read_csv(f"{path}.rows.csv")) == 3  # (a kill here keeps all three)
    again = TableFile(str(path), sweep, resume=True)  # the table and its journal, read back, the journal folded in
    assert [r["design"] for r in again.rows] == [0, 1, 2] and not (tmp_path / "t.parquet.rows.csv").exists()
    assert all(same(x[c], y[c]) for x, y in zip(read_rows(str(path), sweep), whole.rows[:3], strict=True) for c in whole.columns)


def test_when_no_design_is_safe_the_least_unsafe_is_named_with_how_far_past_and_whether_its_plan_meets(engine):
    from app.summary import sweep_rows

    # fig14's radius offsets meet on Viviani's curve at every spacing: no design is safe, and the
    # plan is why; the least unsafe row is the one with the smallest excess
    sw = Sweep.from_dict({"base": {**FIG14, "duration": 12.0}, "vary": [{"path": "formation.spacing", "values": [0.4, 0.8, 1.2]}]})
    table = run_sweep(sw, engine=engine)
    assert not any(r["safe"] for r in table.rows)
    least = table.least_unsafe()
    assert least is not None and least["excess"] == min(r["excess"] for r in table.rows)
    for r in table.rows:
        assert "plan_separation" in r["broken"].split(";") and r["planned_min_separation"] < 0.5
    words = dict(sweep_rows(table))
    assert words["safe"] == "0 of 3" and f"design {least['design']}" in words["least unsafe"]
    assert "its planned paths meet" in words["least unsafe"] and "plan_separation in 3" in words["limits broken"]
    rows = [dict(r) for r in table.rows]
    rows[0]["safe"] = True
    assert SweepTable(table.paths, rows).least_unsafe() is None  # a safe design: nothing to fall back on


def test_a_sweeps_task_lets_its_output_memory_go_when_it_ends(monkeypatch):
    """A task reuses one workspace from flight to flight and holds none after it: a worker thread
    that kept it held its largest flight's outputs after the sweep (151 MB after a 300-drone sweep)."""
    import gc
    import weakref

    from quadcore import sweep as sweep_module
    from quadcore.simulate import Workspace

    made: list[weakref.ref] = []

    class Watched(Workspace):
        def __init__(self) -> None:
            super().__init__()
            made.append(weakref.ref(self))

    monkeypatch.setattr(sweep_module, "Workspace", Watched)
    base = {"n_drones": 3, "duration": 2}
    rows = sweep_module.fly_rows(base, ["formation.spacing"], [[0.5], [1.0]], 0, 0.05)
    assert [r["status"] for r in rows] == ["ok", "ok"] and len(made) == 1  # one workspace for the task's flights
    gc.collect()
    assert made[0]() is None  # let go


def test_the_embedded_cluster_keeps_short_logs_of_its_tasks():
    """Dask's developer logs kept a thousand of the worker's events, each holding a task and its
    designs (megabytes more at each sweep of a long-running server): ours keep ten."""
    from quadcore.sweep import EMBEDDED_LOGS

    engine = Engine(threads=2)
    try:
        sw = Sweep.from_dict({"base": {"n_drones": 3, "duration": 1}, "vary": [{"path": "formation.spacing", "min": 0.4, "max": 1.2, "count": 40}]})
        run_sweep(sw, engine=engine)
        (worker,) = engine._cluster.workers.values()
        n = EMBEDDED_LOGS["distributed.admin.low-level-log-length"]
        assert n == 10 and len(worker.state.stimulus_log) == n and len(worker.state.log) == n  # (full: more than ten events were logged)
    finally:
        engine.close()
