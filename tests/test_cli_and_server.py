"""The command line on the thesis scenarios, and the API against a real uvicorn process."""

import json
import re
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from conftest import ROOT, SCENARIOS
from quadcore import Scenario

CLI = [sys.executable, "-m", "app.cli"]


def _cli(*args, timeout=120):
    return subprocess.run([*CLI, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.json")), ids=lambda p: p.stem)
def test_cli_simulates_thesis_scenarios(path, tmp_path):
    out = tmp_path / "flight.csv"
    r = _cli("simulate", str(path), "--model", "linear", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert re.search(r"^status: +SAFE|^status: +UNSAFE", r.stdout, re.M) and "min separation" in r.stdout and "max tilt" in r.stdout
    lines = out.read_text().splitlines()
    sc = Scenario.load(path)
    assert lines[1].startswith("t,drone,x,y,z")
    assert len(lines) - 2 == sc.n_samples * sc.n_drones


def test_cli_json_out_and_bad_input(tmp_path):
    out = tmp_path / "r.json"
    r = _cli("simulate", str(SCENARIOS / "fig09_circle_v3.json"), "--duration", "3", "--out", str(out))
    assert r.returncode == 0
    body = json.loads(out.read_text())
    assert body["status"] == "ok" and len(body["positions"]) == 301
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"n_drones": 3, "track": {"kind": "circle", "radius": -2}}))
    r = _cli("simulate", str(bad))
    assert r.returncode == 2 and "track.radius" in r.stderr and "(0, 500] m" in r.stderr
    assert _cli("simulate", str(tmp_path / "missing.json")).returncode == 2
    r = _cli("serve", "--port", "0", "--scenario", str(bad), timeout=60)
    assert r.returncode == 2 and "track.radius" in r.stderr
    h = _cli("simulate", "--help")
    assert "--out" in h.stdout and "--model" in h.stdout


def test_cli_flies_runs_in_wind_and_names_bad_air(tmp_path):
    windy = tmp_path / "windy.json"
    windy.write_text(json.dumps({"n_drones": 4, "duration": 8, "model": "linear", "params": {"drag": [0.25, 0.25, 0.25]},
                                 "environment": {"wind": [3, 0, 0], "turbulence": {"seed": 5}}}))  # fmt: skip
    r = _cli("simulate", str(windy), "--runs", "6")
    assert r.returncode == 0, r.stderr
    assert re.search(r"^air: +wind \[3, 0, 0\] m/s, Dryden turbulence", r.stdout, re.M)
    assert re.search(r"^runs: +6 \(seeds 5–10\): within the safety distance in \d+", r.stdout, re.M)
    kalman = {"estimator": {"kind": "kalman"}, "noise": {"position": 0.02, "angles": 0.01}, "rate": 50}
    windy.write_text(json.dumps({"duration": 4, "sensing": kalman}))
    r = _cli("simulate", str(windy))
    assert r.returncode == 0 and re.search(r"^sensing: +kalman from x, y, z, ψ every 20 ms; noise σ position 0.02 m, angles 0.01 rad", r.stdout, re.M)
    r = _cli("simulate", str(windy), "--runs", "0")
    assert r.returncode == 2 and "runs" in r.stderr and "[1, 100]" in r.stderr
    windy.write_text(json.dumps({"environment": {"turbulence": {}}}))
    r = _cli("simulate", str(windy))
    assert r.returncode == 2 and "environment.turbulence" in r.stderr and "mean wind" in r.stderr


def test_cli_analyze_prints_the_design_its_margins_and_json(tmp_path):
    sc = tmp_path / "lqr.json"
    sc.write_text(json.dumps({"controller": {"design": "lqr", "integral": True, "design_params": {"m": 0.55}}}))
    r = _cli("analyze", str(sc))
    assert r.returncode == 0, r.stderr
    assert "LQR, integral action; designed for other parameters" in r.stdout and "gain margin" in r.stdout and " dB" in r.stdout
    j = json.loads(_cli("analyze", str(sc), "--json").stdout)
    assert j["design"] == "lqr" and len(j["closed_loop_eigenvalues"]) == 16 and set(j["margins"]) == {"x", "y", "z", "yaw"}
    assert j["flown_closed_loop_eigenvalues"] != j["closed_loop_eigenvalues"] and "A" not in j


def test_cli_analyze_shows_the_poles_flown_with_the_rotors_lag(tmp_path):
    """With rotor lag the flown poles are not the design's (one more per chain): the text says so
    (and a flight's model row names the lag, or that the linear model leaves it out),
    and the JSON's are, chain by chain, the roots of (τ s + 1) sⁿ + kₙ sⁿ⁻¹ + … + k₁ (numpy's roots
    of the closed form, against the state-space eigenvalues the analysis computes)."""
    sc = tmp_path / "lag.json"
    sc.write_text(json.dumps({"params": {"rotor_time_constant": 0.05}}))
    r = _cli("analyze", str(sc))
    assert r.returncode == 0, r.stderr
    assert re.search(r"^flown drone's poles: .+ \(with the rotors' lag τ = 50 ms: one more pole per chain\)$", r.stdout, re.M)
    assert re.search(r"^flown drone settles: +\(2 %\) x \d+\.\d\d s, y \d+\.\d\d s, z \d+\.\d\d s, yaw \d+\.\d\d s$", r.stdout, re.M)
    j = json.loads(_cli("analyze", str(sc), "--json").stdout)
    assert j["designed_for_flown_drone"] and j["rotor_time_constant"] == 0.05 and j["flown_stable"]
    assert set(j["flown_settling_times"]) == {"x", "y", "z", "yaw"} and j["flown_settling_times"] != j["settling_times"]
    flown = np.array([complex(re_, im) for re_, im in j["flown_closed_loop_eigenvalues"]])
    want = np.concatenate([np.roots(np.polyadd(np.polymul([0.05, 1.0], np.r_[1.0, np.zeros(len(k))]), k[::-1]))
                           for k in (np.array(j["gains"][name]) for name in ("x", "y", "z", "yaw"))])  # fmt: skip
    assert flown.size == want.size == 16
    for w in want:  # each closed-form root matched to a distinct flown pole
        i = int(np.argmin(abs(flown - w)))
        assert abs(flown[i] - w) < 1e-6 * max(1.0, abs(w)), (w, flown)
        flown = np.delete(flown, i)
    r = _cli("simulate", str(sc), "--set", "duration=2")  # the flight's own words say it too
    assert re.search(r"^model: +nonlinear Newton–Euler model with rotor limits and rotor lag τ = 50 ms, 3 drones", r.stdout, re.M), r.stdout
    r = _cli("simulate", str(sc), "--set", "duration=2", "--model", "linear")
    assert re.search(r"^model: +thesis's linear hover model \(without the rotor lag τ = 50 ms\), 3 drones", r.stdout, re.M), r.stdout
    plain = _cli("analyze", "scenarios/fig09_circle_v3.json")
    assert "flown drone's poles" not in plain.stdout  # (no lag, designed for the drone flown: they are the design's)
    assert json.loads(_cli("analyze", "scenarios/fig09_circle_v3.json", "--json").stdout)["rotor_time_constant"] is None


def _get(url, data=None, timeout=30):
    req = urllib.request.Request(url, data=data, headers={"content-type": "application/json"} if data else {})
    with urllib.request.urlopen(req, timeout=timeout) as resp:
        return resp.status, resp.read()


SHOW = {"n_drones": 4, "duration": 20.0, "start": {"kind": "below"}, "takeoff": {"duration": 3.0},
        "formation_changes": [{"at": 5.0, "duration": 4.0, "formation": {"shape": "line", "spacing": 1.2}}],
        "landing": {"at": 14.0, "duration": 5.0}}  # fmt: skip


def test_cli_exports_each_format_and_refuses_bad_options(tmp_path):
    import zipfile

    sc = tmp_path / "show.json"
    sc.write_text(json.dumps(SHOW))
    for fmt, member in (("crazyflie", "cf4.csv"), ("skyc", "show.json"), ("skybrush-csv", "cf1.csv"), ("vviz", "show.vviz")):
        out = tmp_path / f"{fmt}.zip"
        r = _cli("export", str(sc), "--format", fmt, "--out", str(out), "--room", "4", "4", "2", "--max-speed", "1", "--allow-unsafe")
        assert r.returncode == 0, r.stderr
        assert "largest deviation" in r.stdout and "room fit" in r.stdout and f"wrote {out}" in r.stdout
        z = zipfile.ZipFile(out)
        assert member in z.namelist() and json.loads((tmp_path / f"{fmt}.summary.json").read_text())["format"] == fmt
        assert ("summary.json" in z.namelist()) == (fmt != "skybrush-csv")
    r = _cli("export", str(sc), "--format", "px4", "--out", str(tmp_path / "x.zip"))
    assert r.returncode == 2 and "format" in r.stderr and "crazyflie" in r.stderr
    r = _cli("export", str(sc), "--format", "skyc", "--out", str(tmp_path / "x.zip"), "--pieces", "91")
    assert r.returncode == 2 and "pieces" in r.stderr and "[2, 90]" in r.stderr
    r = _cli("export", str(sc), "--format", "crazyflie", "--out", str(tmp_path / "x.zip"), "--pieces", "32")
    assert r.returncode == 2 and "pieces" in r.stderr and "compressed" in r.stderr
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**SHOW, "formation_changes": [{"at": 5.0, "duration": -1.0}]}))
    r = _cli("export", str(bad), "--format", "skyc", "--out", str(tmp_path / "x.zip"))
    assert r.returncode == 2 and "formation_changes[0].duration" in r.stderr


def test_cli_change_search_writes_the_shortest_safe_design(tmp_path):
    sc = tmp_path / "change.json"
    sc.write_text(json.dumps({"n_drones": 7, "duration": 30.0, "formation": {"shape": "v", "spacing": 0.8, "lag": 0.3},
                              "formation_changes": [{"at": 10.0, "duration": 6.0, "formation": {"shape": "line", "spacing": 1.5}}]}))  # fmt: skip
    out = tmp_path / "shortest.json"
    r = _cli("change-search", str(sc), "--out", str(out), "--time-limit", "20")
    assert r.returncode == 0, r.stderr
    assert "shortest safe duration of formation change 1" in r.stdout and "flight" in r.stderr
    d = json.loads(out.read_text())["formation_changes"][0]["duration"]
    assert 0.1 < d < 6.0
    j = json.loads(_cli("change-search", str(sc), "--json", "--time-limit", "20").stdout)
    assert j["duration"] == pytest.approx(d) and j["shorter"]["safe"] is False
    r = _cli("change-search", str(sc), "--index", "3")
    assert r.returncode == 2 and "index" in r.stderr


@pytest.fixture(scope="module")
def api_server():
    proc = subprocess.Popen([*CLI, "serve", "--port", "0", "--no-gui"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    url = None
    deadline = time.time() + 60
    while time.time() < deadline and url is None:
        line = proc.stdout.readline()
        m = re.search(r"home:\s+(http://\S+)/", line)
        if m:
            url = m.group(1)
    assert url, "server did not start"
    threading.Thread(target=proc.stdout.read, daemon=True).start()
    yield url
    proc.terminate()
    proc.wait(10)


def test_real_uvicorn_serves_thesis_scenario(api_server):
    assert "127.0.0.1" in api_server
    status, body = _get(api_server + "/api/scenarios/fig14_viviani_v21")
    scenario = json.loads(body)
    status, body = _get(api_server + "/api/simulate", json.dumps(scenario).encode())
    assert status == 200
    result = json.loads(body)
    assert result["status"] == "ok" and len(result["positions"][0]) == 21
    status, body = _get(api_server + "/api/simulate?format=csv&output_rate=10", json.dumps(scenario).encode())
    assert body.decode().count("\n") == 2 + 301 * 21


def test_real_uvicorn_exports_a_show(api_server):
    import io
    import zipfile

    status, body = _get(api_server + "/api/export?format=skyc&allow_unsafe=true", json.dumps(SHOW).encode())
    assert status == 200
    show = json.loads(zipfile.ZipFile(io.BytesIO(body)).read("show.json"))
    assert show["version"] == 1 and len(show["swarm"]["drones"]) == 4
    try:
        _get(api_server + "/api/export?format=gcode", json.dumps(SHOW).encode())
    except urllib.error.HTTPError as err:
        assert err.code == 422 and json.loads(err.read())["detail"][0]["field"] == "format"
    else:
        raise AssertionError("an unknown format was accepted")


def test_health_answers_while_a_large_run_is_in_progress(api_server):
    big = json.loads((SCENARIOS / "fig14_viviani_v21.json").read_text())
    big.update(n_drones=1000, formation={"shape": "v", "spacing": 0.003, "lag": 0.005})
    done = {}

    def post():
        t0 = time.perf_counter()
        done["status"], _ = _get(api_server + "/api/simulate?output_rate=1", json.dumps(big).encode(), timeout=120)
        done["s"] = time.perf_counter() - t0

    th = threading.Thread(target=post)
    th.start()
    time.sleep(0.05)
    health_times = []
    while th.is_alive() and len(health_times) < 20:
        t0 = time.perf_counter()
        status, _ = _get(api_server + "/api/health")
        health_times.append(time.perf_counter() - t0)
        assert status == 200
    th.join(120)
    assert done["status"] == 200
    assert health_times and min(health_times) < 0.5


def test_a_sweep_job_on_real_uvicorn_while_the_api_answers(api_server):
    """POST /api/sweeps answers 202 at once; while the sweep flies on the embedded Dask engine the
    rest of the API answers; DELETE stops it; a small sweep's Parquet table reads in pandas."""
    import io

    import pandas as pd

    fig14 = json.loads((SCENARIOS / "fig14_viviani_v21.json").read_text())
    long = {"base": fig14, "vary": [{"path": "controller.pole_scale", "min": 0.5, "max": 1.5, "count": 3000}]}
    status, body = _get(api_server + "/api/sweeps", json.dumps(long).encode())
    job = json.loads(body)
    assert status == 202 and job["status"] == "running" and job["total"] == 3000
    url = f"{api_server}/api/sweeps/{job['id']}"
    deadline = time.time() + 60
    while json.loads(_get(url)[1])["done"] == 0 and time.time() < deadline:
        time.sleep(0.2)
    health_times = []
    for _ in range(10):
        t0 = time.perf_counter()
        assert _get(api_server + "/api/health")[0] == 200
        health_times.append(time.perf_counter() - t0)
    small = {**json.loads((SCENARIOS / "fig09_circle_v3.json").read_text()), "duration": 5.0}
    assert _get(api_server + "/api/simulate?output_rate=10", json.dumps(small).encode())[0] == 200
    state = json.loads(_get(url)[1])
    assert state["status"] == "running" and 0 < state["done"] < 3000  # the sweep was flying throughout
    assert min(health_times) < 0.5
    req = urllib.request.Request(url, method="DELETE")
    with urllib.request.urlopen(req, timeout=30) as resp:
        assert json.loads(resp.read())["status"] == "cancelled"

    sweep = {"base": small, "vary": [{"path": "formation.spacing", "values": [0.5, 1.0]}]}
    job = json.loads(_get(api_server + "/api/sweeps", json.dumps(sweep).encode())[1])
    url = f"{api_server}/api/sweeps/{job['id']}"
    deadline = time.time() + 60
    while not json.loads(_get(url)[1])["finished"] and time.time() < deadline:
        time.sleep(0.1)
    table = pd.read_parquet(io.BytesIO(_get(url + "?format=parquet")[1]))
    assert table["formation.spacing"].tolist() == [0.5, 1.0] and (table["status"] == "ok").all()


def test_the_served_socket_answers_without_nagle_delay():
    """Each connection accepted on serve's socket has TCP_NODELAY (asyncio sets it only for a socket
    made with proto TCP): without it a kept-alive client waited ~40 ms a request (delayed ACKs)."""
    import asyncio
    import socket

    from app.launcher import _bound_socket

    async def accepted_nodelay() -> int:
        sock = _bound_socket("127.0.0.1", 0)
        seen: asyncio.Future = asyncio.get_running_loop().create_future()

        class Probe(asyncio.Protocol):
            def connection_made(self, transport):
                seen.set_result(transport.get_extra_info("socket").getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY))

        server = await asyncio.get_running_loop().create_server(Probe, sock=sock)
        _reader, writer = await asyncio.open_connection("127.0.0.1", sock.getsockname()[1])
        try:
            return await asyncio.wait_for(seen, 10)
        finally:
            writer.close()
            server.close()

    assert asyncio.run(accepted_nodelay()) == 1
