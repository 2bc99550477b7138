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
