"""A new user's first minute: cold (empty numba cache) against warm, side by side.

Rows: the CLI's ``simulate scenarios/fig09_circle_v3.json`` (nonlinear, then linear; with
``--variants`` also with each option that takes its own path through the loop); ``serve``
answering its first nonlinear flight (the designer's default design through the API, no browser:
the warm-up's own time); and ``serve`` with a real headless Chromium opening the designer:
seconds from the printed URLs to the panel's first words, to the first picture (the default
design's 21 drones in the scene: on a first start possibly the linear model's, shown while the
nonlinear loop compiles) and to the nonlinear one. Each is timed in the page, on its clock (the
same as this script's): the second animation frame after the page first had it, the frame that
painted it (checked at every frame; the test tool's own polling runs on the page's timers, which
the software renderer's back-to-back frames starve: on one cold start its read of the page's text
waited 6 s).
Headless Chromium renders WebGL in software here (about a core of the two while the page is
open), so the designer rows count that too; the API row is the same start without it. Each is
run on an empty cache (``NUMBA_CACHE_DIR`` a fresh folder, as after ``pip install``) and
again on the cache that run left. Needs Debian's ``chromium`` for the designer rows.

    python benchmarks/bench_first_start.py [--no-browser] [--variants]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from _browser import FLAGS, MARK_PAINTED_JS  # (benchmarks/, the script's folder, is on the path)

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "app.cli"]
STATUS = ("Starting…", "Computing", "Preparing", "SAFE", "UNSAFE", "NOT SIMULATED")
STATUS_JS = " || ".join(f"document.body.innerText.includes({w!r})" for w in STATUS)
COUNT_JS = """() => { const m = window.__viserMutable; if (!m || !m.nodeRefFromName) return -1;
  const node = m.nodeRefFromName["/drones"]; if (!node) return -1; let c = -1;
  node.traverse(o => { if (o.isInstancedMesh) c = Math.max(c, o._instancesCount !== undefined ? o._instancesCount : o.count); });
  return c; }"""
# run in the page from its first script on: at each animation frame, whether it now has its first
# words, the first picture (21 drones) and the nonlinear flight's verdict (the badge's state, not
# "busy", and its model); each is recorded when painted (``MARK_PAINTED_JS``)
FIRSTS_JS = f"""window.__first = {{}};
(() => {{ const count = {COUNT_JS}, paint = {MARK_PAINTED_JS}, mark = (k) => paint(window.__first, k);
  const tick = () => {{
    if (!('words' in window.__first) && document.body && (t => {list(STATUS)!r}.some(w => t.includes(w)))(document.body.innerText)) mark('words');
    if (!('picture' in window.__first) && count() === 21) mark('picture');
    const b = document.getElementById('fd-verdict-badge');
    if (b && b.dataset.state !== 'busy' && b.textContent.endsWith(', nonlinear')) mark('nonlinear');
    if (Object.keys(window.__first).length < 3) requestAnimationFrame(tick); }};
  requestAnimationFrame(tick); }})();"""


VARIANTS = {  # each option that takes its own code path in the loop, on fig09 (the designer's default: a plan)
    "a Kalman filter": ["--set", "sensing.estimator.kind=kalman", "--set", "sensing.noise.position=0.02", "--set", "sensing.noise.angles=0.01"],
    "integral action": ["--set", "controller.integral=true"],
    "flat feedforward": ["--set", "controller.feedforward=flat"],
    "rotor lag": ["--set", "params.rotor_time_constant=0.03"],
    "downwash": ["--set", "environment.downwash=true"],
    "the designer's default (a plan)": ["scenarios/designer_default.json"],
}


def cli(cache: str, *args: str) -> float:
    """Seconds of ``simulate`` on fig09 with ``args`` (or of the scenario file they start with)."""
    scenario = [] if args and args[0].endswith(".json") else ["scenarios/fig09_circle_v3.json"]
    t0 = time.perf_counter()
    subprocess.run([*CLI, "simulate", *scenario, *args], cwd=ROOT, check=True,
                   capture_output=True, env=dict(os.environ, NUMBA_CACHE_DIR=cache))  # fmt: skip
    return time.perf_counter() - t0


def serve(cache: str, which: str, *args: str) -> tuple[subprocess.Popen[str], str]:
    """``serve`` started on the cache, once it has printed its URLs: the process and its ``which``
    URL ("home" or "designer"); its further output is read (and dropped) on a thread."""
    proc = subprocess.Popen([*CLI, "serve", "--port", "0", "--gui-port", "0", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=dict(os.environ, NUMBA_CACHE_DIR=cache))  # fmt: skip
    url = None
    while url is None:
        line = proc.stdout.readline() if proc.stdout else ""
        if not line:
            raise RuntimeError("serve exited")
        m = re.search(rf"{which}:\s+(\S+)", line)
        url = m.group(1) if m else None
    threading.Thread(target=proc.stdout.read, daemon=True).start()  # type: ignore[union-attr]
    return proc, url


def api_first_flight(cache: str) -> float:
    """Seconds from the printed URLs to the answer of the first nonlinear flight asked of the API
    (the designer's default design, ``POST /api/simulate``: it waits for the warm-up's loop), with
    no browser on the machine."""
    import json
    import urllib.request

    from app.resources import default_example

    proc, url = serve(cache, "home", "--no-gui")
    try:
        t0 = time.perf_counter()
        body = json.dumps({**default_example(), "model": "nonlinear"}).encode()
        req = urllib.request.Request(url + "api/simulate", data=body, headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=300) as r:
            r.read()
        return time.perf_counter() - t0
    finally:
        proc.terminate()
        proc.wait(10)


def designer(cache: str, chromium: str) -> tuple[float, float, float, str]:
    """Seconds from the printed URLs to the panel's first words, to the first picture (the linear
    model's, shown meanwhile on a first start) and to the first picture of the nonlinear flight."""
    from playwright.sync_api import sync_playwright

    proc, url = serve(cache, "designer")
    try:
        t0 = time.time()  # (the page's Date.now() is the same clock)
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=chromium, args=FLAGS)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.add_init_script(FIRSTS_JS)
            page.goto(url)
            page.wait_for_function(f"() => {STATUS_JS}", timeout=120000, polling=100)
            text = page.inner_text("body")
            i = max(text.find(w) for w in STATUS)
            words = text[max(0, i) : i + 220].replace("\n", " ")
            page.wait_for_function("() => window.__first.nonlinear && window.__first.picture", timeout=180000, polling=200)
            first = page.evaluate("() => window.__first")
            browser.close()
        return first["words"] / 1e3 - t0, first["picture"] / 1e3 - t0, first["nonlinear"] / 1e3 - t0, words
    finally:
        proc.terminate()
        proc.wait(10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--no-browser", action="store_true")
    ap.add_argument("--variants", action="store_true", help="also each option's first flight (CLI)")
    args = ap.parse_args()
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    print(f"{'what':<44} | {'cold (empty cache) s':>20} | {'warm s':>7}")
    print("-" * 78)
    with tempfile.TemporaryDirectory() as cache:
        cold = cli(cache)
        print(f"{'CLI simulate fig09 (nonlinear)':<44} | {cold:>20.1f} | {cli(cache):>7.2f}", flush=True)
    with tempfile.TemporaryDirectory() as cache:
        cold = cli(cache, "--model", "linear")
        print(f"{'CLI simulate fig09 --model linear':<44} | {cold:>20.1f} | {cli(cache, '--model', 'linear'):>7.2f}", flush=True)
    for name, extra in VARIANTS.items() if args.variants else ():
        with tempfile.TemporaryDirectory() as cache:
            cold = cli(cache, *extra)
            print(f"{'CLI simulate fig09 with ' + name:<44} | {cold:>20.1f} | {cli(cache, *extra):>7.2f}", flush=True)
    with tempfile.TemporaryDirectory() as cache:
        cold = api_first_flight(cache)
        print(f"{'serve (API): URLs -> first nonlinear flight':<44} | {cold:>20.1f} | {api_first_flight(cache):>7.2f}", flush=True)
    if chromium and not args.no_browser:
        with tempfile.TemporaryDirectory() as cache:
            w0, p0, n0, words = designer(cache, chromium)
            w1, p1, n1, _ = designer(cache, chromium)
        print(f"{'designer: URLs printed -> first words':<44} | {w0:>20.1f} | {w1:>7.1f}")
        print(f"{'designer: URLs printed -> first picture':<44} | {p0:>20.1f} | {p1:>7.1f}")
        print(f"{'designer: URLs printed -> nonlinear picture':<44} | {n0:>20.1f} | {n1:>7.1f}")
        print(f"first words on a cold start: {words!r}")


if __name__ == "__main__":
    main()
