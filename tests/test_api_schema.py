"""The OpenAPI schema tells the truth: schemathesis, generated from /openapi.json, sends more
than 500 requests to a real uvicorn process and runs all of its checks (no 5xx, every status
code documented, every response matching its model, schema-valid data accepted, schema-invalid
data refused, methods not allowed answered so) and one of ours: every 4xx names its field.

schemathesis runs as its own CLI (``st run``): its pytest plugin does not run on pytest 9.
Positive cases must keep the rules between fields that the schema's description lists
(``st_hooks.py``, written out independently of the core).
"""

import json
import os
import re
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import pytest

from conftest import ROOT

ST = Path(sys.executable).with_name("st")


@pytest.fixture(scope="module")
def api_url():
    # sweep jobs the fuzzing starts stop after 5 s, so that they do not slow the requests after them
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", "0", "--no-gui", "--sweep-seconds", "5"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    url = None
    deadline = time.time() + 60
    while time.time() < deadline and url is None:
        m = re.search(r"home:\s+(http://\S+)/", proc.stdout.readline())
        url = m.group(1) if m else None
    assert url, "server did not start"
    threading.Thread(target=proc.stdout.read, daemon=True).start()
    # requests must answer within schemathesis's response-time limit: let serve's background
    # warm-up compile every loop first (on a fresh clone numba compiles each for 15-20 s, once)
    t0 = time.time()
    while not json.loads(urllib.request.urlopen(f"{url}/api/health", timeout=10).read())["compiled"]:
        assert time.time() - t0 < 600, "the warm-up did not finish in 600 s"
        time.sleep(1.0)
    print(f"warm-up finished {time.time() - t0:.0f} s after the server started")
    yield url
    proc.terminate()
    proc.wait(10)


def test_schemathesis_finds_nothing(api_url, tmp_path):
    report = tmp_path / "report.json"
    checked = tmp_path / "checked.txt"  # one line per response our own check read: its status code
    env = dict(os.environ, SCHEMATHESIS_HOOKS="st_hooks", PYTHONPATH=str(ROOT / "tests"), FD_ST_CHECKED=str(checked))
    cmd = [str(ST), "run", f"{api_url}/openapi.json", "--checks", "all", "--mode", "all", "--max-examples", "30",
           "--seed", "7", "--workers", "2", "--request-timeout", "120", "--suppress-health-check", "all",
           "--report", "json", "--report-json-path", str(report)]  # fmt: skip
    r = subprocess.run(cmd, cwd=ROOT / "tests", env=env, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stdout[-6000:] + r.stderr[-2000:]
    rep = json.loads(report.read_text())
    assert rep["complete"] and rep["operations"]["tested"] == rep["operations"]["total"] >= 7
    assert rep["test_cases"]["generated"] >= 500, rep["test_cases"]
    assert rep["test_cases"]["with_failures"] == 0 and not rep["failures"] and not rep["errors"]
    # our check read every case's response, and hundreds were refusals (seen 2026-12-25: 10,511 cases
    # generated and checked, 9,993 refusals)
    codes = [int(c) for c in checked.read_text().split()]
    assert len(codes) >= rep["test_cases"]["generated"], (len(codes), rep["test_cases"])
    assert sum(400 <= c < 500 for c in codes) >= 100, sorted(set(codes))


def test_every_4xx_names_its_field(api_url):
    """Refusals from the core, FastAPI's own query checks and the path's enum share one shape."""
    import urllib.error
    import urllib.request

    def post(path, body):
        req = urllib.request.Request(api_url + path, data=body, headers={"content-type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=30) as resp:
                return resp.status, json.loads(resp.read())
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read())

    cases = [
        ("/api/simulate", b'{"n_drones": 0}', "n_drones"),
        ("/api/simulate?output_rate=0", b"{}", "output_rate"),
        ("/api/simulate?include=everything", b"{}", "include"),
        ("/api/simulate?format=xml", b"{}", "format"),
        ("/api/analyze", b"{nope", "scenario"),
        ("/api/analyze", b'{"track": {"kind": "circle", "speed": 3}}', "track.speed"),
    ]
    for path, body, field in cases:
        status, data = post(path, body)
        assert status == 422, (path, status, data)
        assert data["detail"][0]["field"] == field and field in data["detail"][0]["msg"] + field, data
