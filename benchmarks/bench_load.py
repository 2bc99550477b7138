"""The server under load: 50 concurrent simulate requests, a running sweep job and three designer
tabs at once, against a real ``serve`` (uvicorn and viser) on loopback.

Prints, beside each target: the requests answered and their errors, the simulate answers'
latency (median, p99), ``GET /api/health``'s latency while the load runs (polled every 20 ms:
median, p99; target p99 ≤ 0.5 s), and the server's resident memory before the load (after a
first flight and a first sweep: the embedded Dask cluster stays up once started), at its peak
and after it (target: back within 10 % of the start; also given against the start with a first
designer tab opened and closed, which loads what a tab's first use needs once). Needs Debian's ``chromium`` for the tabs.

    python benchmarks/bench_load.py [--requests 50] [--tabs 3]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from _browser import FLAGS  # (benchmarks/, the script's folder, is on the path)

ROOT = Path(__file__).resolve().parents[1]
SIMULATE = json.loads((ROOT / "tests" / "data" / "v21_below_no_takeoff.json").read_text())  # 21 drones, 30 s, nonlinear: the old default
SWEEP = {"base": "fig14_viviani_v21", "vary": [{"path": "formation.spacing", "min": 0.3, "max": 1.5, "count": 40},
                                               {"path": "controller.pole_scale", "min": 0.5, "max": 2.0, "count": 20}]}  # fmt: skip


def rss_mb(pid: int) -> float:
    """Resident memory of process ``pid`` (MB)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def request(method: str, url: str, body: object | None = None, timeout: float = 600.0) -> tuple[int, float, bytes]:
    """(status, seconds, body) of one request; status 0 where the connection failed."""
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, method=method, headers={"Content-Type": "application/json"})
    t0 = time.perf_counter()
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, time.perf_counter() - t0, r.read()
    except urllib.error.HTTPError as e:
        return e.code, time.perf_counter() - t0, e.read()
    except OSError:
        return 0, time.perf_counter() - t0, b""


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))] if xs else float("nan")


def open_tabs(designer: str, n: int, drawn: list[int], stop: threading.Event) -> None:
    """``n`` designer tabs in one Chromium, each waited for until its first flight is drawn (the
    verdict on its panel, counted in ``drawn``), closed once ``stop`` is set."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None or n == 0:
        return
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=FLAGS)
        pages = [browser.new_page(viewport={"width": 1400, "height": 900}) for _ in range(n)]
        for page in pages:
            page.goto(designer)
        for page in pages:
            page.wait_for_function("() => ['WARNINGS', 'OK —', 'DIVERGED', 'SAFE', 'UNSAFE'].some(w => document.body.innerText.includes(w))",
                                   timeout=300000, polling=500)  # fmt: skip
            drawn[0] += 1
        while not stop.is_set():
            time.sleep(0.2)
        browser.close()


def load_round(args: argparse.Namespace, api: str, designer: str, pid: int) -> dict:
    """One round of the load: the sweep job started, the tabs opened, the simulate requests sent
    at once; the health polls and the memory meanwhile, and the memory 3 s after (tabs closed,
    sweep deleted)."""
    peak = [rss_mb(pid)]
    health: list[float] = []
    health_errors = [0]
    stop = threading.Event()

    def watch() -> None:
        while not stop.is_set():
            status, took, _ = request("GET", f"{api}/api/health", timeout=10)
            health.append(took)
            health_errors[0] += status != 200
            peak[0] = max(peak[0], rss_mb(pid))
            time.sleep(0.02)

    tabs_ok = [0]
    tab_thread = threading.Thread(target=open_tabs, args=(designer, args.tabs, tabs_ok, stop), daemon=True)
    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    tab_thread.start()
    status, _, body = request("POST", f"{api}/api/sweeps", SWEEP)
    job = json.loads(body)["id"] if status == 202 else None
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max(1, args.requests)) as pool:
        answers = list(pool.map(lambda _: request("POST", f"{api}/api/simulate", SIMULATE), range(args.requests)))
    load_s = time.perf_counter() - t0
    while args.tabs and tabs_ok[0] < args.tabs and tab_thread.is_alive():
        time.sleep(0.2)
    sweep_state = json.loads(request("GET", f"{api}/api/sweeps/{job}")[2]) if job else {}
    if job:
        request("DELETE", f"{api}/api/sweeps/{job}")
    stop.set()
    tab_thread.join(60)
    watcher.join(10)
    time.sleep(3.0)  # the answers' memory handed back, the closed tabs' sessions gone
    return {"answers": answers, "load_s": load_s, "sweep": sweep_state, "tabs": tabs_ok[0], "health": health,
            "health_errors": health_errors[0], "peak": peak[0], "after": rss_mb(pid)}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--requests", type=int, default=50)
    ap.add_argument("--tabs", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2, help="the load this many times: memory after each against the start")
    args = ap.parse_args()
    data = tempfile.mkdtemp(prefix="bench-load-")
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", "0", "--gui-port", "0", "--data-dir", data], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    urls: dict[str, str] = {}
    try:
        while len(urls) < 2:
            line = proc.stdout.readline() if proc.stdout else ""
            if not line:
                raise RuntimeError("serve exited")
            m = re.search(r"formation-designer (home|designer):\s+(\S+)", line)
            if m:
                urls[m.group(1)] = m.group(2).rstrip("/")
        threading.Thread(target=proc.stdout.read, daemon=True).start()  # type: ignore[union-attr]
        api = urls["home"]
        while json.loads(request("GET", f"{api}/api/health")[2])["compiled"] is not True:
            time.sleep(0.5)
        # the steady state before the load: a flight flown and the sweep engine started (a tiny sweep),
        # what a server holds after its first minutes (the embedded Dask cluster stays up once started)
        request("POST", f"{api}/api/simulate", SIMULATE)
        tiny = {"base": "fig09_circle_v3", "vary": [{"path": "formation.spacing", "values": [0.5, 1.0]}]}
        status, _, body = request("POST", f"{api}/api/sweeps", tiny)
        first = json.loads(body)["id"]
        while not json.loads(request("GET", f"{api}/api/sweeps/{first}")[2])["finished"]:
            time.sleep(0.2)
        request("DELETE", f"{api}/api/sweeps/{first}")
        time.sleep(2.0)  # (the server trims its heaps a second after its work)
        before = rss_mb(proc.pid)
        if args.tabs:  # and a first designer tab opened and closed: what its first use loads stays (modules, images' codecs)
            stop = threading.Event()
            stop.set()
            open_tabs(urls["designer"], 1, [0], stop)
            time.sleep(3.0)
        warm = rss_mb(proc.pid)

        rounds = [load_round(args, api, urls["designer"], proc.pid) for _ in range(args.rounds)]
    finally:
        proc.terminate()
        proc.wait(30)
        shutil.rmtree(data, ignore_errors=True)
    rows = []
    for k, r in enumerate(rounds, 1):
        answers = r["answers"]
        errors = sum(1 for st, _, _ in answers if st != 200)
        lat = [t for st, t, _ in answers if st == 200]
        sw, health = r["sweep"], r["health"]
        rows += [
            (f"round {k}: simulate requests answered 200", f"{len(answers) - errors} of {len(answers)}", "all"),
            (f"round {k}: simulate latency median / p99 s",
             f"{pct(lat, 0.5):.2f} / {pct(lat, 0.99):.2f} (the {len(answers)} in {r['load_s']:.1f} s)", ""),
            (f"round {k}: sweep job meanwhile", f"{sw.get('status', 'not started')}, {sw.get('done', 0)} of {sw.get('total', 0)} designs",
             "running, no error"),
            (f"round {k}: designer tabs drawn", f"{r['tabs']} of {args.tabs}", "all"),
            (f"round {k}: /api/health median / p99 s", f"{pct(health, 0.5):.3f} / {pct(health, 0.99):.3f} ({len(health)} polls, "
             f"{r['health_errors']} errors)", "p99 ≤ 0.5"),
            (f"round {k}: memory peak / after MB", f"{r['peak']:.0f} / {r['after']:.0f} ({100 * (r['after'] / before - 1):+.0f} % of the start, "
             f"{100 * (r['after'] / warm - 1):+.0f} % of the first tab's)", "after within 10 %"),
        ]  # fmt: skip
    rows[:0] = [("server memory at the start MB", f"{before:.0f} (a flight and a sweep flown)", ""),
                ("  and after a first designer tab MB", f"{warm:.0f} (opened, drawn and closed)", "")]
    width = max(len(r[0]) for r in rows)
    print(f"{'what':<{width}} | {'measured':<56} | target")
    print("-" * (width + 75))
    for what, got, want in rows:
        print(f"{what:<{width}} | {got:<56} | {want}")
    print(f"machine: {os.cpu_count()} cores; one run of each round (run it again to see the spread)")


if __name__ == "__main__":
    main()
