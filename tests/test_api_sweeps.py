"""/api/sweeps: 202 and a job id, progress, the table as JSON, CSV and Parquet, cancel, bounds."""

import io
import json
import time

import pandas as pd
import pytest
from fastapi.testclient import TestClient

from app.api import create_app
from app.sweeps import MAX_ACTIVE_JOBS
from conftest import SCENARIOS, wait_until
from quadcore.sweep import Sweep, run_sweep

FIG09 = json.loads((SCENARIOS / "fig09_circle_v3.json").read_text())
FIG14 = json.loads((SCENARIOS / "fig14_viviani_v21.json").read_text())
SMALL = {"base": {**FIG09, "duration": 6.0, "sample_rate": 50.0},
         "vary": [{"path": "formation.spacing", "values": [0.1, 0.8]},
                  {"path": "controller.pole_scale", "min": 0.5, "max": 2, "count": 3}]}  # fmt: skip
LONG = {"base": FIG14, "vary": [{"path": "controller.pole_scale", "min": 0.5, "max": 1.5, "count": 5000}]}


@pytest.fixture(scope="module")
def client():
    with TestClient(create_app()) as c:  # the lifespan: the jobs' engine closes with the app
        yield c


def _wait(client, job_id, timeout=60.0):
    assert wait_until(lambda: client.get(f"/api/sweeps/{job_id}").json()["finished"], timeout)
    return client.get(f"/api/sweeps/{job_id}").json()


def test_a_sweep_job_gives_the_table_as_json_csv_and_parquet(client):
    r = client.post("/api/sweeps", json=SMALL)
    assert r.status_code == 202
    job = r.json()
    assert job["total"] == 6 and job["paths"] == ["formation.spacing", "controller.pole_scale"] and not job["finished"] or job["done"] == 6
    state = _wait(client, job["id"])
    assert state["status"] == "done" and state["done"] == 6 and "embedded" in state["engine"]
    expected = run_sweep(Sweep.from_dict(SMALL)).records()
    assert state["rows"] == expected and state["columns"][:3] == ["design", "formation.spacing", "controller.pole_scale"]
    csv = client.get(f"/api/sweeps/{job['id']}?format=csv")
    assert csv.headers["content-type"].startswith("text/csv")
    pq = client.get(f"/api/sweeps/{job['id']}?format=parquet")
    assert pq.headers["content-type"] == "application/vnd.apache.parquet"
    a, b = pd.read_csv(io.StringIO(csv.text)), pd.read_parquet(io.BytesIO(pq.content))
    assert a["min_separation"].tolist() == b["min_separation"].tolist() == [row["min_separation"] for row in expected]
    assert (b["safe"] == [row["safe"] for row in expected]).all()
    assert job["id"] in [j["id"] for j in client.get("/api/sweeps").json()]
    assert client.delete(f"/api/sweeps/{job['id']}").json()["status"] == "done"  # a finished job is forgotten
    assert client.get(f"/api/sweeps/{job['id']}").status_code == 404


@pytest.mark.parametrize("patch, field", [
    ({"vary": [{"path": "formation.spcing", "values": [1]}]}, "vary[0].path"),
    ({"vary": [{"path": "formation.spacing", "min": 0.1, "max": 99}]}, "vary[0].max"),
    ({"mode": "grd"}, "mode"),
    ({"base": {"n_drones": -1}}, "base.n_drones"),
    ({"samples": 0, "mode": "random"}, "samples"),
])  # fmt: skip
def test_bad_sweeps_are_422_naming_the_field(client, patch, field):
    r = client.post("/api/sweeps", json={**SMALL, **patch})
    assert r.status_code == 422
    detail = r.json()["detail"][0]
    assert detail["field"] == field and detail["loc"][0] == "body", detail
    assert client.post("/api/sweeps", content=b"{nope").status_code == 422
    assert client.post("/api/sweeps", json=[1, 2]).json()["detail"][0]["field"] == "sweep"


def test_delete_cancels_a_running_job_and_only_a_few_run_at_once(client):
    jobs = [client.post("/api/sweeps", json=LONG).json() for _ in range(MAX_ACTIVE_JOBS)]
    busy = client.post("/api/sweeps", json=LONG)
    assert busy.status_code == 429 and "at most" in busy.json()["detail"][0]["msg"]
    early = client.get(f"/api/sweeps/{jobs[0]['id']}?format=csv")
    assert early.status_code == 409 and "running" in early.json()["detail"][0]["msg"]
    assert wait_until(lambda: client.get(f"/api/sweeps/{jobs[0]['id']}").json()["done"] > 0, 30)
    assert "embedded" in client.get(f"/api/sweeps/{jobs[0]['id']}").json()["engine"]  # where it runs, while it runs
    t0 = time.perf_counter()
    for j in jobs:
        state = client.delete(f"/api/sweeps/{j['id']}").json()
        assert state["status"] == "cancelled" and 0 <= state["done"] < 5000 and state["finished"]
        assert len(state["rows"]) == state["done"]  # the last answer holds the rows done
        designs = [r["design"] for r in state["rows"]]
        assert designs == sorted(set(designs))  # in design order, each once
        assert client.get(f"/api/sweeps/{j['id']}").status_code == 404  # and the job is gone
    assert time.perf_counter() - t0 < 10
    assert client.post("/api/sweeps", json=SMALL).status_code == 202  # room again


def test_unknown_job_is_404(client):
    for r in (client.get("/api/sweeps/nope"), client.delete("/api/sweeps/nope")):
        assert r.status_code == 404 and r.json()["detail"][0]["field"] == "job_id"


def test_the_catalog_lists_what_a_sweep_may_vary(client):
    cat = client.get("/api/catalog").json()["sweeps"]
    assert "controller.pole_scale" in cat["paths"] and cat["modes"] == ["grid", "random"]
    assert cat["limits"]["max_flights"] == 100_000 and "min_separation" in cat["columns"]


def test_the_base_may_be_a_shipped_scenarios_name(client):
    spec = json.loads((SCENARIOS.parent / "sweeps" / "fig14_spacing_pole_scale.json").read_text())
    spec["vary"][0]["count"], spec["vary"][1]["count"] = 2, 1  # the example file, smaller
    job = client.post("/api/sweeps", json=spec).json()
    state = _wait(client, job["id"])
    assert state["status"] == "done" and state["total"] == 2
    fig14 = Sweep.from_dict({**spec, "base": FIG14})
    assert state["rows"] == run_sweep(fig14).records()
    bad = client.post("/api/sweeps", json={**spec, "base": "fig99"})
    assert bad.status_code == 422 and bad.json()["detail"][0]["field"] == "base"


# --- a server restarted under a running sweep --------------------------------------------------------
def _serve(data_dir):
    """A real ``serve`` (uvicorn, no designer) keeping its jobs in ``data_dir``: (process, base URL)."""
    import re
    import subprocess
    import sys
    import threading

    from conftest import ROOT

    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", "0", "--no-gui", "--data-dir", str(data_dir)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    url, deadline = None, time.time() + 60
    while url is None and time.time() < deadline:
        m = re.search(r"home:\s+(http://\S+)/", proc.stdout.readline())
        url = m.group(1) if m else None
    assert url, "server did not start"
    threading.Thread(target=proc.stdout.read, daemon=True).start()
    return proc, url


def _http(method, url, body=None):
    import urllib.error
    import urllib.request

    req = urllib.request.Request(url, method=method, data=None if body is None else json.dumps(body).encode(),
                                 headers={"Content-Type": "application/json"})  # fmt: skip
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


@pytest.mark.parametrize("how", ["SIGKILL", "SIGTERM"])
def test_a_server_restarted_under_a_running_sweep_keeps_its_rows_and_resumes_it(tmp_path, how):
    import signal

    n = 200  # ≈ 3 s of flights on two cores: a SIGTERM's graceful stop (2 s) comes before the end
    spec = {"base": FIG14, "vary": [{"path": "formation.spacing", "min": 0.3, "max": 1.2, "count": 20},
                                    {"path": "controller.pole_scale", "min": 0.6, "max": 1.4, "count": 10}]}  # fmt: skip
    proc, url = _serve(tmp_path)
    try:
        status, job = _http("POST", f"{url}/api/sweeps", spec)
        assert status == 202, job
        jid = job["id"]
        assert wait_until(lambda: _http("GET", f"{url}/api/sweeps/{jid}")[1]["done"] >= 10, 240)
        seen = _http("GET", f"{url}/api/sweeps/{jid}")[1]["done"]
        proc.send_signal(getattr(signal, how))
    finally:
        proc.wait(30)
    proc, url = _serve(tmp_path)
    try:
        status, got = _http("GET", f"{url}/api/sweeps/{jid}")
        assert status == 200 and got["status"] == "interrupted" and got["finished"], got
        assert seen <= got["done"] < n and len(got["rows"]) == got["done"]  # every row it had reported, and more if they finished
        assert [r["design"] for r in got["rows"]] == sorted({r["design"] for r in got["rows"]})
        status, again = _http("POST", f"{url}/api/sweeps/{jid}/resume")
        assert status == 202 and again["status"] == "running"
        assert _http("POST", f"{url}/api/sweeps/{jid}/resume")[0] == 409  # running: not twice
        assert wait_until(lambda: _http("GET", f"{url}/api/sweeps/{jid}")[1]["finished"], 240)
        final = _http("GET", f"{url}/api/sweeps/{jid}")[1]
    finally:
        proc.terminate()
        proc.wait(30)
    assert final["status"] == "done" and final["done"] == n
    assert final["rows"] == run_sweep(Sweep.from_dict(spec)).records()  # the rows of a sweep never interrupted, none twice


@pytest.mark.parametrize("vary", [
    [{"path": "formation.spacing", "values": [True]}],  # a switch's value for a number: once accepted by the schema
    [{"path": "formation.spacing", "values": [0.5, 0.7]}],
    [{"path": "formation.spacing", "min": 0.2, "max": 1}],
    [{"path": "formation.spacing", "min": 0.2}],
    [{"path": "formation.spacing", "values": [0.5], "min": 0.2, "max": 1}],
    [{"path": "controller.integral", "values": [True, False]}],
    [{"path": "controller.integral", "values": [1]}],
    [{"path": "controller.integral", "min": 0, "max": 1}],
    [{"path": "n_drones", "values": [2.5]}],
    [{"path": "n_drones", "values": [4, 6]}],
    [{"min": 0.2, "max": 1}],
    [{"path": "formation.spacing", "min": -1, "max": 1, "scale": "log"}],
    [{"path": "formation.spacing", "min": 0.1, "max": 1, "scale": "log"}],
])  # fmt: skip
def test_the_sweep_schema_accepts_what_the_server_accepts(client, vary):
    """For the rules the schema states (types by the kind of field, values or a range, log > 0)
    the schema and the server agree, case by case."""
    import jsonschema_rs

    schema = client.get("/openapi.json").json()["paths"]["/api/sweeps"]["post"]["requestBody"]["content"]["application/json"]["schema"]
    body = {"base": "fig09_circle_v3", "vary": vary}
    valid = jsonschema_rs.validator_for(schema).is_valid(body)
    r = client.post("/api/sweeps", json=body)
    if r.status_code == 202:
        client.delete(f"/api/sweeps/{r.json()['id']}")
    assert valid == (r.status_code == 202), (valid, r.status_code, r.text[:300])
