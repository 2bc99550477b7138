"""Big formations in the designer, in a real Chromium: how long a slider change takes to redraw,
and whether playback and the camera stay live, at 21 (the default), 1,000 and 5,000 drones.

Each case is a design served by ``formation-designer serve --scenario`` (a 32 × 32 or 71 × 71 wall of
drones 1.5 m apart flying a line, 30 s; 5,000 drones at 20 Hz, the designer's work budget) and
opened in a headless Chromium. Rows:
- **change → page**: the Control tab's "Pattern speed σ" typed in (five values), to the second
  animation frame after the next flight's verdict badge changed in the page (the scene's data are
  sent with it, in one batch): the frame that painted it; median and worst. Timed in the page (a
  MutationObserver on the badge, then two frames; the page's clock, the same as this script's):
  the test tool's own polling runs on the page's timers, which the back-to-back frames of the
  software renderer starve, and it saw the badge about a second after the page had it (1,000
  drones). Targets (issue 24): 0.5 s linear, 1.5 s nonlinear at 1,000 drones.
- ``--paused``: the same with playback paused (the page draws a frame only when the scene changes).
- the 3-D view is drawn one pixel wide unless ``--painted`` (WebGL here renders in software, on the
  same two cores as the server: a full-size view costs about a second a frame). At one pixel the
  software renderer still processes every triangle and line of the scene each frame, as a GPU
  would, and the page's frames are paced by it. (Hiding the canvas instead, ``display: none``,
  measured nothing true: the page kept 60 frames/s while the hidden view's frames piled up in the
  renderer, until a tab switch waited for all of them: minutes at 5,000 drones.)
- **playback**: samples of the flight shown per second in the page (the time slider's value read
  every 100 ms for 5 s while playing) and frames painted per second.
- **camera drag**: frames painted per second while the mouse orbits the view for 3 s.
- **most messages a frame**: the most the page applied at one frame during the changes, while
  playing (viser's client applies every message it holds at each frame: poses sent faster than
  the page takes in a new scene pile up behind it; the designer keeps at most two poses in flight).
The server's own time from the change to the scene sent is read from the Results tab's "Last
update" line of each change, as the page receives it ("with page", the median), beside the same
change in a session with no browser on the machine ("server alone": on this 2-core machine
Chromium's software renderer shares the cores).

    python benchmarks/bench_big.py [--repeats 5] [--cases 21,1000,5000]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from _browser import FLAGS, MARK_PAINTED_JS  # (benchmarks/, the script's folder, is on the path)

ROOT = Path(__file__).resolve().parents[1]
RUN_JS = "() => { const b = document.getElementById('fd-verdict-badge'); return b ? Number(b.dataset.run) : -1; }"
STATE_JS = "() => { const b = document.getElementById('fd-verdict-badge'); return b ? b.dataset.state : ''; }"
# when each run's verdict badge was painted (``MARK_PAINTED_JS``), seen by a MutationObserver (its
# callback a microtask of the change itself, never starved as timers are)
PAINTED_JS = f"""() => {{ window.__painted = {{}}; const mark = {MARK_PAINTED_JS};
  new MutationObserver(() => {{ const b = document.getElementById('fd-verdict-badge');
    if (b && b.dataset.run !== undefined) mark(window.__painted, b.dataset.run); }})
  .observe(document.body, {{subtree: true, childList: true, attributes: true}}); }}"""
COUNT_FRAMES_JS = """(ms) => new Promise(r => { let n = 0; const t0 = performance.now();
  const f = () => { n++; if (performance.now() - t0 < ms) requestAnimationFrame(f); else r(n / ((performance.now() - t0) / 1000)); };
  requestAnimationFrame(f); })"""
VIEWPORT = {"width": 1280, "height": 720}
ONE_PIXEL_JS = """() => { const box = document.querySelector('canvas[data-engine]').parentElement.parentElement;
  box.style.setProperty('width', '1px', 'important'); box.style.setProperty('height', '1px', 'important'); }"""
TARGETS = {(1000, "linear"): 0.5, (1000, "nonlinear"): 1.5}
# the messages the page applies at each frame (viser's client drains its whole queue once a frame),
# and among them the Results tab's "Last update" lines (the designer's own time of each change)
DRAINS_JS = """() => { const q = window.__viserMutable.messageQueue; window.__drains = []; window.__updates = [];
  const splice = q.splice.bind(q); q.splice = (a, b, ...r) => { window.__drains.push(b); const out = splice(a, b, ...r);
    for (const m of out) { const md = m && m.type === 'GuiUpdateMessage' && m.updates ? m.updates._markdown : undefined;
      if (typeof md === 'string' && md.startsWith('Last update:')) window.__updates.push(md); }
    return out; }; }"""
UPDATES_JS = "() => window.__updates.length"


def wall(n: int, model: str, rate: float) -> dict:
    cols = int(np.ceil(np.sqrt(n)))
    offsets = [[(j % cols - cols / 2) * 1.5, 0.0, (j // cols) * 1.5] for j in range(n)]
    return {"n_drones": n, "model": model, "formation": {"shape": "custom", "offsets": offsets},
            "track": {"kind": "line", "speed": 1.0, "height": 3}, "start": {"kind": "reference"}, "duration": 30, "sample_rate": rate}  # fmt: skip


def design(n: int, model: str) -> dict:
    if n == 21:
        return {**json.loads((ROOT / "scenarios" / "designer_default.json").read_text()), "model": model}
    return wall(n, model, 100.0 if n <= 1000 else 20.0)


def serve(scenario: Path, data: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", "0", "--gui-port", "0", "--scenario", str(scenario),
                             "--data-dir", data], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    while True:
        line = proc.stdout.readline() if proc.stdout else ""
        if not line:
            raise RuntimeError("serve exited")
        m = re.search(r"designer:\s+(\S+)", line)
        if m:
            threading.Thread(target=proc.stdout.read, daemon=True).start()  # type: ignore[union-attr]
            return proc, m.group(1)


def _input(page, label: str):
    row = page.get_by_text(label, exact=True).last.locator("xpath=ancestor::*[.//input[not(@type='hidden')]][1]")
    return row.locator("input:not([type='hidden'])").first


def _fps(page) -> float:
    page.wait_for_function("() => window.__fps !== null", timeout=60000, polling=100)
    return float(page.evaluate("() => window.__fps"))


def case(chromium: str, n: int, model: str, repeats: int, painted: bool = True, paused: bool = False) -> dict:
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "design.json"
        path.write_text(json.dumps(design(n, model)))
        proc, url = serve(path, tmp)
        try:
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=chromium, args=FLAGS)
                page = browser.new_page(viewport=VIEWPORT)
                page.goto(url)
                if not painted:  # the 3-D view one pixel wide: its geometry processed every frame, hardly a pixel filled
                    page.wait_for_function("() => !!document.querySelector('canvas[data-engine]')", timeout=600000, polling=200)
                    page.evaluate(ONE_PIXEL_JS)
                page.wait_for_function(f"({RUN_JS})() >= 1", timeout=600000, polling=100)
                if paused:
                    page.get_by_text("Play", exact=True).last.click()
                page.evaluate(DRAINS_JS)
                page.evaluate(PAINTED_JS)
                page.get_by_role("tab", name="Control").click()
                box = _input(page, "Pattern speed σ (rad/s)")
                to_page: list[float] = []
                for v in (2.1, 2.2, 2.3, 2.4, 2.5, 2.6, 2.7)[:repeats]:
                    run, seen_updates = page.evaluate(RUN_JS), page.evaluate(UPDATES_JS)
                    box.fill(f"{v:g}")
                    t0 = time.time()
                    box.press("Enter")
                    page.wait_for_function(f"({RUN_JS})() > {run} || ({STATE_JS})() === 'refused'", timeout=600000, polling=20)
                    if page.evaluate(STATE_JS) == "refused":
                        raise RuntimeError(f"{n} drones: the change was refused: " + page.inner_text("#fd-verdict-badge"))
                    painted_at = f"() => window.__painted[String({run} + 1)]"
                    page.wait_for_function(painted_at, timeout=60000, polling=20)
                    to_page.append(page.evaluate(painted_at) / 1e3 - t0)
                    page.wait_for_function(f"({UPDATES_JS})() > {seen_updates}", timeout=60000, polling=20)  # (sent after the badge)
                time.sleep(2.0)  # (the poses of the last change's first seconds)
                most_a_frame = max(page.evaluate("() => window.__drains"), default=0)
                lines = page.evaluate("() => window.__updates")
                server_ms = [float(m.group(1)) for m in (re.search(r"Last update: (\d+) ms", line) for line in lines) if m]
                page.get_by_role("tab", name="Results").click()
                if paused:  # (played again for the playback rows)
                    page.get_by_text("Play", exact=True).last.click()
                # playback: the time slider's value while playing, read every 100 ms, and frames painted
                slider = _input(page, "Time (s)").element_handle(timeout=120000)  # (found once: reading it then never waits)
                seen, t_end = [], time.perf_counter() + 5.0
                page.evaluate(f"() => {{ window.__fps = null; ({COUNT_FRAMES_JS})(5000).then(v => {{ window.__fps = v; }}); }}")
                while time.perf_counter() < t_end:
                    seen.append(slider.evaluate("e => e.value"))
                    time.sleep(0.1)
                play_fps = _fps(page)
                shown_per_s = (len(set(seen)) - 1) / 5.0
                # the camera: orbit with the mouse for 3 s, counting frames painted
                page.mouse.move(500, 450)
                page.mouse.down()
                page.evaluate(f"() => {{ window.__fps = null; ({COUNT_FRAMES_JS})(3000).then(v => {{ window.__fps = v; }}); }}")
                t_end = time.perf_counter() + 3.0
                x = 500
                while time.perf_counter() < t_end:
                    x = 300 + (x + 15) % 400
                    page.mouse.move(x, 450)
                    time.sleep(0.05)
                page.mouse.up()
                cam_fps = _fps(page)
                browser.close()
        finally:
            proc.terminate()
            proc.wait(10)
    return {"to_page": to_page, "server_ms": server_ms, "shown_per_s": shown_per_s, "play_fps": play_fps,
            "cam_fps": cam_fps, "most_a_frame": most_a_frame}  # fmt: skip


def alone(n: int, model: str, repeats: int) -> float:
    """The designer's own time (ms) from a change to the scene sent, with no browser on the machine:
    a session on a viser server in this process, the same control changed."""
    import viser

    from app.gui.session import Session

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    session = Session(server, design(n, model))
    try:
        _wait(lambda: session.runs >= 1)
        times = []
        for v in (2.1, 2.2, 2.3, 2.4, 2.5, 2.6, 2.7)[:repeats]:
            runs = session.runs
            session.pole_speed.value = v
            _wait(lambda runs=runs: session.runs > runs)
            times.append(session.timing.total_ms)
        return statistics.median(times)
    finally:
        session.close()
        server.stop()


def _wait(ok, timeout: float = 600.0) -> None:
    end = time.monotonic() + timeout
    while not ok():
        if time.monotonic() > end:
            raise TimeoutError
        time.sleep(0.02)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cases", default="21,1000,5000")
    ap.add_argument("--painted", action="store_true", help="draw the 3-D view at its full size (software WebGL here: slow)")
    ap.add_argument("--paused", action="store_true", help="playback paused during the changes")
    args = ap.parse_args()
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if not chromium:
        sys.exit("needs Debian's chromium")
    view = "painted" if args.painted else "drawn 1 × 1 px"
    playback = "paused" if args.paused else "playing"
    print(f"3-D view in the page: {view}; playback {playback} during the changes; {os.cpu_count()} cores shared by the server and Chromium")
    print(f"{'design':<27} | {'server alone ms':>15} | {'with page ms':>12} | {'change→page s':>21} | {'target s':>8} | "
          f"{'samples/s playing':>17} | {'fps playing':>11} | {'fps camera':>10} | {'most messages a frame':>21}")  # fmt: skip
    print("-" * 174)
    for n in (int(x) for x in args.cases.split(",")):
        for model in ("linear", "nonlinear"):
            name = f"{n:,} drones {model}" + (" 20 Hz" if n > 1000 else "")
            own = alone(n, model, args.repeats)
            try:
                r = case(chromium, n, model, args.repeats, painted=args.painted, paused=args.paused)
            except Exception as exc:  # noqa: BLE001 - a row that says why, and the next case
                print(f"{name:<27} | {own:>15.0f} | failed in the page: {type(exc).__name__}: {str(exc)[:120]}", flush=True)
                continue
            target = TARGETS.get((n, model))
            with_page = statistics.median(r["server_ms"]) if r["server_ms"] else float("nan")
            print(f"{name:<27} | {own:>15.0f} | {with_page:>12.0f} | {statistics.median(r['to_page']):>8.2f} (max {max(r['to_page']):>5.2f}) | "
                  f"{'' if target is None else f'{target:.1f}':>8} | {r['shown_per_s']:>17.1f} | {r['play_fps']:>11.1f} | {r['cam_fps']:>10.1f} | "
                  f"{r['most_a_frame']:>21}",
                  flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
