"""End to end: a real headless Chromium against `formation-designer serve` on free ports."""

import os
import re
import shutil
import subprocess
import sys
import threading
import time

import pytest

from conftest import ROOT

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
if CHROMIUM is None:
    if os.environ.get("FD_REQUIRE_BROWSER"):
        raise RuntimeError("chromium is required for the browser test (FD_REQUIRE_BROWSER is set)")
    pytest.skip("chromium not installed (CI installs it)", allow_module_level=True)

from playwright.sync_api import sync_playwright  # noqa: E402

OUT = ROOT / "test-output"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip

COUNT_JS = """() => {
  const m = window.__viserMutable; if (!m || !m.nodeRefFromName) return -1;
  const refs = m.nodeRefFromName; const node = refs["/drones"]; if (!node) return -1;
  let count = -1;
  const obj = node.current !== undefined ? node.current : node;
  if (!obj || !obj.traverse) return -1;
  // viser batches with InstancedMesh2, whose instance count is _instancesCount
  obj.traverse(o => { if (o.isInstancedMesh) count = Math.max(count, o._instancesCount !== undefined ? o._instancesCount : o.count); });
  return count;
}"""

# where each drone lands in the camera's view: [x, y] in normalised device coordinates (visible inside
# [-1, 1]) and the depth in front of the camera (m; viser's projection is reversed-z, so no NDC depth test)
VIEW_JS = """() => {
  const m = window.__viserMutable; const cam = m.camera; const node = m.nodeRefFromName["/drones"];
  cam.updateMatrixWorld(true);
  let mesh = null; node.traverse(o => { if (o.isInstancedMesh) mesh = o; });
  const n = mesh._instancesCount !== undefined ? mesh._instancesCount : mesh.count;
  const mi = mesh.matrixWorld.clone(); const v = cam.position.clone(); const out = [];
  for (let i = 0; i < n; i++) {
    mi.identity(); mesh.getMatrixAt(i, mi);
    v.set(0, 0, 0).applyMatrix4(mi).applyMatrix4(mesh.matrixWorld).applyMatrix4(cam.matrixWorldInverse);
    const depth = -v.z;
    v.applyMatrix4(cam.projectionMatrix);
    out.push([v.x, v.y, depth]);
  }
  return out;
}"""
STATUS = ("Starting", "Computing", "Preparing", "UNSAFE", "SAFE")
STATUS_JS = " || ".join(f"document.body.innerText.includes({w!r})" for w in STATUS)
# instance colours as the page holds them (sRGB hex), per drone
COLORS_JS = """() => { const node = window.__viserMutable.nodeRefFromName["/drones"]; let mesh = null;
  node.traverse(o => { if (o.isInstancedMesh) mesh = o; });
  const n = mesh._instancesCount !== undefined ? mesh._instancesCount : mesh.count; const out = [];
  for (let i = 0; i < n; i++) { const col = new mesh.material.color.constructor(); mesh.getColorAt(i, col); out.push(col.getHexString()); }
  return out; }"""
RENDER_JS = "() => { const r = window.__viserTestpoints.rendererInfo.render; return [r.frame, r.calls, r.triangles]; }"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """serve on an empty numba cache, as after a fresh install: the first tab meets a first start."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path_factory.mktemp("numba-cache")))
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", "0", "--gui-port", "0"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)  # fmt: skip
    urls = {}
    deadline = time.time() + 90
    while time.time() < deadline and len(urls) < 3:
        line = proc.stdout.readline()
        m = re.search(r"formation-designer (home|designer|API docs):\s+(\S+)", line)
        if m:
            urls[m.group(1)] = m.group(2)
    assert len(urls) == 3, urls
    urls["printed_at"] = time.perf_counter()
    threading.Thread(target=proc.stdout.read, daemon=True).start()
    yield urls
    proc.terminate()
    proc.wait(10)


def test_designer_in_chromium(server):
    OUT.mkdir(exist_ok=True)
    with sync_playwright() as pw:
        # launch() gives every run a fresh, temporary profile (it refuses --user-data-dir)
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        context = browser.new_context(viewport={"width": 1400, "height": 900})  # one profile: its tabs share localStorage
        page = context.new_page()
        page.set_default_timeout(150_000)  # clicks and typing wait for a page busy drawing
        page.goto(server["home"])
        assert "formation-designer" in page.content()
        page.wait_for_function("() => document.getElementById('designer').href.includes(':')", timeout=10000, polling=200)
        page.goto(server["designer"])
        # a first start: the panel says what it is preparing before the first picture arrives
        page.wait_for_function(f"() => {STATUS_JS}", timeout=150000, polling=200)
        said = page.inner_text("body")
        drones_then = page.evaluate(COUNT_JS)
        page.wait_for_function(f"({COUNT_JS})() === 21", timeout=150000, polling=500)
        first_picture = time.perf_counter() - server["printed_at"]
        print(f"first picture {first_picture:.1f} s after serve printed its URLs (empty compile cache)")
        assert drones_then == -1 or any(w in said for w in ("Preparing", "Computing", "Starting")), said[:300]
        # generous timeouts: software WebGL draws the whole scene on the CPU, and the CI machine is shared
        # pause playback: software WebGL re-renders every pose update, starving the page
        _set_checkbox(page, "Play", False)  # (the server owns the state: it may be busy compiling)
        # set the N slider through its number box (arrow keys would also steer viser's camera)
        row = page.get_by_text("N drones", exact=True).first.locator("xpath=ancestor::*[.//input[not(@type='hidden')]][1]")
        n_box = row.locator("input:not([type='hidden'])").first
        n_box.fill("23")
        n_box.press("Tab")
        page.wait_for_function(f"({COUNT_JS})() === 23", timeout=150000, polling=500)
        # the tab row fits one line at 1,400 px: one tab per task
        tops = page.evaluate("() => [...document.querySelectorAll('[role=tab]')].map(t => Math.round(t.getBoundingClientRect().top))")
        assert len(tops) == 7 and len(set(tops)) == 1, tops
        # a second tab of the same browser (its profile) opens the browser's design in progress (23 drones), as its own copy
        other = context.new_page()
        other.set_default_timeout(150_000)
        other.goto(server["designer"])
        other.wait_for_function(f"({COUNT_JS})() === 23", timeout=150000, polling=500)
        other.close()
        page.wait_for_function(f"({COUNT_JS})() === 23", timeout=150000, polling=500)
        # a pole change updates the analysis text
        page.get_by_role("tab", name="Control").click()
        box = page.locator("input[value^='-1.6']").first
        box.fill("-3, -3.5, -4, -4.5")
        box.press("Enter")
        page.wait_for_function("() => document.body.innerText.includes('-4.5')", timeout=150000, polling=500)
        assert "Closed-loop poles" in page.inner_text("body")
        # the camera is framed on the formation: every drone is inside the view
        # (software WebGL: assert on the scene's state, not on pixels)
        ndc = page.evaluate(VIEW_JS)
        assert len(ndc) == 23
        outside = [i for i, (x, y, depth) in enumerate(ndc) if not (abs(x) < 1 and abs(y) < 1 and depth > 0)]
        assert not outside, f"drones {outside} are outside the camera's view: {ndc}"
        frame, calls, triangles = page.evaluate(RENDER_JS)
        assert frame > 0 and calls > 0 and triangles > 0, (frame, calls, triangles)
        page.screenshot(path=str(OUT / "designer.png"))
        check_drones_stand_out_from_their_paths(OUT / "designer.png", ndc)
        check_drones_drawn_navy_when_seen_from_above(page)
        check_line_track_stays_in_view(page)
        check_red_means_now(page, server)
        check_one_click_download(page)
        check_choosing_a_preset_loads_it(page)  # (on the File tab the step before opened)
        check_explore_draws_a_curve(page)
        check_plan_timeline_and_export(page)
        check_wind_arrow_and_runs_band(page)
        check_playback_follows_the_tab(page)
        browser.close()


def check_drones_stand_out_from_their_paths(png, ndc):
    """The drones are drawn in their own colour, not in the light blue of their paths: around most
    followers' places on the screenshot (``ndc``: each drone's place in the view) there is a pixel
    of the navy the followers are drawn in (red below 80, blue over red by 50), which neither the
    paths (120, 160, 235), the ground's grid nor a navy washed out by the scene's light are."""
    import numpy as np
    from PIL import Image

    image = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h, w, _ = image.shape
    seen = []
    for x, y, _depth in ndc[1:]:  # (the leader is gold)
        px, py = int((x + 1) / 2 * w), int((1 - y) / 2 * h)
        around = image[max(py - 6, 0) : py + 7, max(px - 6, 0) : px + 7].reshape(-1, 3)
        seen.append(bool(((around[:, 0] < 80) & (around[:, 2] - around[:, 0] > 50)).any()))
    assert sum(seen) >= 0.75 * len(seen), f"only {sum(seen)} of {len(seen)} followers drawn in navy: {seen}"


def check_drones_drawn_navy_when_seen_from_above(page):
    """At 35 s the formation is seen from above, and viser's default lights (intensity 3 from above)
    drew the drones' tops pale: (95, 132, 190), 2 of 20 followers with a navy pixel. With the paths
    hidden (the Results tab's View), only the drones' own colour is looked at there."""
    page.get_by_role("tab", name="Results").click()
    for label in ("Show the planned paths", "Show the flown paths"):
        _set_checkbox(page, label, False)
    _show_time(page, 35)
    time.sleep(4)  # (software WebGL: the new poses are drawn a frame or two later)
    ndc = page.evaluate(VIEW_JS)
    page.screenshot(path=str(OUT / "designer_from_above.png"))
    check_drones_stand_out_from_their_paths(OUT / "designer_from_above.png", ndc)
    for label in ("Show the planned paths", "Show the flown paths"):
        _set_checkbox(page, label, True)


def _set_checkbox(page, label, value):
    """Tick or untick the checkbox labelled ``label``, as the server tells its state back."""
    row = page.get_by_text(label, exact=True).first.locator("xpath=ancestor::*[.//input[@type='checkbox']][1]")
    box = row.locator("input[type='checkbox']").first
    for _ in range(20):
        if box.is_checked() == value:
            return
        box.click(force=True)
        time.sleep(1.5)
    assert box.is_checked() == value, label


def _row_input(page, label):
    row = page.get_by_text(label, exact=True).last.locator("xpath=ancestor::*[.//input[not(@type='hidden')]][1]")
    return row.locator("input:not([type='hidden'])").first


def _choose(page, label, option):
    """Pick ``option`` in the dropdown labelled ``label`` (a Mantine select)."""
    _row_input(page, label).click()
    page.get_by_role("option", name=option, exact=True).click()


def _show_time(page, t):
    box = _row_input(page, "Time (s)")
    box.fill(f"{t:g}")
    box.press("Tab")


def _all_in_view(page):
    ndc = page.evaluate(VIEW_JS)
    return [i for i, (x, y, depth) in enumerate(ndc) if not (abs(x) < 1 and abs(y) < 1 and depth > 0)], ndc


def check_line_track_stays_in_view(page):
    """After a switch to the line track every drone is in view at the start, middle and end."""
    page.get_by_role("tab", name="Formation").click()
    _choose(page, "Track", "line")
    page.wait_for_function("() => document.body.innerText.includes('Line speed')", timeout=150000, polling=500)
    page.wait_for_function(f"({COUNT_JS})() === 23", timeout=150000, polling=500)
    time.sleep(3)  # the new flight and the framing arrive together; let the page apply them
    for t in (0.0, 15.0, 30.0):
        _show_time(page, t)
        time.sleep(2)
        outside, ndc = _all_in_view(page)
        assert not outside, f"t = {t}: drones {outside} out of view: {ndc}"


def check_red_means_now(page, server):
    """The page's colours: red exactly for the drones that break a limit at the shown time, as
    computed here from the same design flown through the REST API."""
    import json as _json
    import urllib.request

    import numpy as np

    # the page does not expose its design: fly the one this test set up (default, 23 drones, line, x poles)
    body = _json.loads(urllib.request.urlopen(server["home"] + "api/scenarios/designer_default", timeout=30).read())
    body.update(n_drones=23, track={"kind": "line", "height": body["track"]["height"]})
    body["controller"]["poles"] = {**body["controller"]["poles"], "x": [-3, -3.5, -4, -4.5]}
    req = urllib.request.Request(server["home"] + "api/simulate?include=rotors", data=_json.dumps(body).encode(),
                                 headers={"content-type": "application/json"})  # fmt: skip
    f = _json.loads(urllib.request.urlopen(req, timeout=120).read())
    pos, att, rot = (np.array(f[k], dtype=float) for k in ("positions", "attitudes", "rotor_speeds"))
    lim = f["metrics"]["limits"]
    for t in (0.5, 2.0, 20.0):
        _show_time(page, t)
        time.sleep(2)
        k = int(round(t * 100))
        tilt = np.degrees(np.arccos(np.cos(att[k, :, 0]) * np.cos(att[k, :, 1]))) > lim["tilt_limit"]
        sat = ((rot[k] >= f["metrics"]["rotor_limit"]) | (rot[k] <= 0)).any(axis=1)
        d = np.linalg.norm(pos[k][:, None] - pos[k][None], axis=2) + np.eye(len(pos[k])) * 1e9
        now = tilt | sat | (d.min(axis=1) < lim["safety_distance"])
        hexes = page.evaluate(COLORS_JS)
        assert len(hexes) == len(now)
        page_red = np.array([_is_red(h) for h in hexes])
        assert np.array_equal(page_red, now), (t, np.flatnonzero(page_red), np.flatnonzero(now), hexes)


def _is_red(hexstr):
    r, g, b = (int(hexstr[i : i + 2], 16) for i in (0, 2, 4))
    return r > 150 and g < 40 and b < 40


def check_explore_draws_a_curve(page):
    """The Explore tab sweeps the design shown on the embedded Dask engine and draws the curve."""
    page.get_by_role("tab", name="Explore").click()
    _row_input(page, "A points").fill("4")
    _row_input(page, "A points").press("Enter")
    page.get_by_role("button", name="Explore").click()
    page.wait_for_function("() => document.body.innerText.includes('Explored 4 of 4 designs')", timeout=150000, polling=500)
    title = page.locator(".u-title", has_text="closest pair (m) against formation.spacing")
    title.wait_for(state="visible", timeout=30000)  # the curve, drawn by uPlot
    page.get_by_text("Pick: point along A", exact=True).last.scroll_into_view_if_needed()
    # scrolled down the panel, the verdict stays in sight: its badge is fixed over the 3-D view
    badge = page.locator("#fd-verdict-badge")
    box, view = badge.bounding_box(), page.viewport_size
    assert box is not None and view is not None and badge.is_visible()
    assert 0 <= box["y"] and box["y"] + box["height"] <= view["height"] and 0 <= box["x"] and box["x"] + box["width"] <= view["width"]
    assert badge.inner_text().startswith(("SAFE", "UNSAFE"))
    page.screenshot(path=str(OUT / "explore.png"))


def check_plan_timeline_and_export(page):
    """A formation change added at the playback time shows on the timeline under the slider;
    the File tab's export downloads a Skybrush show of the design (3 drones: the preset loaded)."""
    import io
    import json as _json
    import zipfile

    _show_time(page, 8)
    page.get_by_role("tab", name="Plan").click()
    page.get_by_role("button", name="Add a change at the playback time").click()
    page.wait_for_function("() => document.querySelectorAll('.fd-timeline .fd-window[data-kind=\"change\"]').length === 1",
                           timeout=150000, polling=500)  # fmt: skip
    assert "formation change 1 8–12 s" in page.inner_text("body")
    page.locator(".fd-timeline").first.scroll_into_view_if_needed()
    page.screenshot(path=str(OUT / "plan.png"))
    page.get_by_role("tab", name="Files").click()
    _choose(page, "Export format", "skyc")
    page.get_by_role("button", name="Export", exact=True).click()  # the preset's drones come too close: refused, saying why
    page.wait_for_function("() => document.body.innerText.includes('Not exported: the flight is not safe')", timeout=150000, polling=500)
    page.screenshot(path=str(OUT / "export_refused.png"))
    page.get_by_role("button", name="Close", exact=True).click()
    # the dialog gone first (a click while it fades lands on its overlay), then the box ticked as the server tells it back
    page.get_by_role("button", name="Close", exact=True).wait_for(state="hidden", timeout=60000)
    _set_checkbox(page, "Export even if unsafe", True)
    with page.expect_download(timeout=150000) as dl:
        page.get_by_role("button", name="Export", exact=True).click()
    z = zipfile.ZipFile(io.BytesIO(open(dl.value.path(), "rb").read()))
    show = _json.loads(z.read("show.json"))
    summary = _json.loads(z.read("summary.json"))
    assert len(show["swarm"]["drones"]) == 3 and summary["max_deviation"] <= 0.02 and summary["safe"] is False
    assert "formation change 1" in [t["name"] for t in summary["transitions"]] and set(summary["ground"]) == {"takeoff", "landing"}
    page.wait_for_function("() => document.body.innerText.includes('largest deviation from the planned paths')", timeout=60000, polling=500)


def check_wind_arrow_and_runs_band(page):
    """The Wind & sensing tab: a mean wind with drag and turbulence shows as an arrow in the scene;
    five runs add the percentile band to the error plot and say how many came too close."""
    page.get_by_role("tab", name="Air & sensing").click()
    for label, value in (("Drag A per axis (kg/s)", "0.25"), ("Wind speed (m/s)", "3"), ("Runs (seeds flown)", "5")):
        box = _row_input(page, label)
        box.fill(value)
        box.press("Tab")
    turb = page.get_by_text("Dryden turbulence", exact=True).first.locator("xpath=ancestor::*[.//input[@type='checkbox']][1]")
    turb.locator("input[type='checkbox']").first.click(force=True)
    page.wait_for_function("() => !!window.__viserMutable.nodeRefFromName['/wind']", timeout=150000, polling=500)
    page.wait_for_function("() => document.body.innerText.includes('5 runs')", timeout=150000, polling=500)
    page.get_by_role("tab", name="Results").click()
    page.wait_for_function("() => document.body.innerText.includes('runs 95 %')", timeout=60000, polling=500)
    page.get_by_role("tab", name="Air & sensing").click()
    page.screenshot(path=str(OUT / "wind.png"))


def check_playback_follows_the_tab(page):
    """The tab reports the frames it draws (playback paces itself by them) and when it is hidden
    (playback pauses), through viser's websocket; the panel says which."""
    page.wait_for_function("() => document.body.innerText.includes(\"Playback at the display's pace\")", timeout=60000, polling=500)
    hide = ("h => { Object.defineProperty(document, 'hidden', {configurable: true, get: () => h}); "
            "document.dispatchEvent(new Event('visibilitychange')); }")
    page.evaluate(f"({hide})(true)")
    page.wait_for_function("() => document.body.innerText.includes('Playback paused while this tab is hidden')", timeout=60000, polling=500)
    page.evaluate(f"({hide})(false)")
    page.wait_for_function("() => document.body.innerText.includes(\"Playback at the display's pace\")", timeout=60000, polling=500)


def check_one_click_download(page):
    page.get_by_role("tab", name="Files").click()
    with page.expect_download(timeout=60000) as dl:
        page.get_by_text("Download scenario JSON", exact=True).click()
    path = dl.value.path()
    import json as _json

    data = _json.loads(open(path, encoding="utf-8").read())
    assert data["n_drones"] == 23 and data["track"]["kind"] == "line" and "changed in the designer" in data["description"]


def check_choosing_a_preset_loads_it(page):
    _choose(page, "Thesis preset", "fig09_circle_v3")
    page.wait_for_function(f"({COUNT_JS})() === 3", timeout=150000, polling=500)


TIME_JS = """() => { const rows = [...document.querySelectorAll('*')].filter(e => e.childElementCount === 0 && e.textContent === 'Time (s)');
  for (const r of rows) { let p = r; for (let i = 0; i < 6 && p; i++) { p = p.parentElement;
    const box = p && p.querySelector("input:not([type='hidden'])"); if (box) return parseFloat(box.value); } } return null; }"""


def _fly(server, body):
    import json as _json
    import urllib.request

    req = urllib.request.Request(server["home"] + "api/simulate?output_rate=10", data=_json.dumps(body).encode(),
                                 headers={"content-type": "application/json"})  # fmt: skip
    return _json.loads(urllib.request.urlopen(req, timeout=120).read())


def test_the_verdict_takes_the_view_to_a_problem_and_no_design_is_lost(server):
    """Issue 24 in a real Chromium: the default reads SAFE; fig14's separation row moves playback to
    its time and frames both drones of the pair; pin + change shows the deltas; undo steps back;
    a reload restores the design in progress; a shared link opens it in another browser."""
    import json as _json
    import urllib.request

    OUT.mkdir(exist_ok=True)
    fig14 = _json.loads(urllib.request.urlopen(server["home"] + "api/scenarios/fig14_viviani_v21", timeout=30).read())
    want = _fly(server, fig14)["metrics"]
    pair, when = want["min_separation_pair"], want["min_separation_time"]
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        context = browser.new_context(viewport={"width": 1000, "height": 640})  # its own localStorage (a small view: software WebGL draws faster)
        page = context.new_page()
        page.set_default_timeout(150_000)
        page.goto(server["designer"])
        page.wait_for_function(f"({COUNT_JS})() === 21", timeout=150000, polling=500)
        page.wait_for_function("() => document.body.innerText.includes('SAFE —')", timeout=150000, polling=500)
        assert "UNSAFE" not in page.inner_text("body")
        page.screenshot(path=str(OUT / "verdict_safe.png"))
        page.get_by_role("tab", name="Files").click()
        _choose(page, "Thesis preset", "fig14_viviani_v21")
        page.wait_for_function("() => document.body.innerText.includes('UNSAFE (')", timeout=150000, polling=500)
        row = page.get_by_role("button", name=re.compile(r"^separation · "))
        row.click()
        page.wait_for_function(f"() => {{ const t = ({TIME_JS})(); return t !== null && Math.abs(t - {when}) < 0.06; }}",
                               timeout=60000, polling=500)  # fmt: skip
        deadline = time.time() + 60
        while time.time() < deadline:  # the camera's move arrives with the pose of that time
            ndc = page.evaluate(VIEW_JS)
            if all(abs(ndc[i][0]) < 1 and abs(ndc[i][1]) < 1 and ndc[i][2] > 0 for i in pair):
                break
            time.sleep(0.5)
        assert all(abs(ndc[i][0]) < 1 and abs(ndc[i][1]) < 1 and ndc[i][2] > 0 for i in pair), (pair, [ndc[i] for i in pair])
        page.get_by_role("tab", name="Results").click()  # the drone chosen: its own numbers
        page.wait_for_function(f"() => document.body.innerText.includes('Drone #{pair[0]}')", timeout=60000, polling=500)
        page.screenshot(path=str(OUT / "verdict_problem.png"))
        # pin, change, compare; undo steps back
        page.get_by_role("button", name="Pin", exact=True).click()
        page.get_by_role("tab", name="Formation").click()
        row = page.get_by_text("N drones", exact=True).first.locator("xpath=ancestor::*[.//input[not(@type='hidden')]][1]")
        n_box = row.locator("input:not([type='hidden'])").first
        n_box.fill("9")
        n_box.press("Tab")
        page.wait_for_function(f"({COUNT_JS})() === 9", timeout=150000, polling=500)
        page.wait_for_function("() => document.body.innerText.includes('Against the pinned design') && "
                               "/max tilt: [0-9.]+ ° \\(Δ -[1-9]/.test(document.body.innerText)", timeout=60000, polling=500)  # fmt: skip
        text = page.inner_text("body")
        assert "(Δ " in text and "max tilt" in text and "steady error" in text
        page.screenshot(path=str(OUT / "verdict_compare.png"))
        page.get_by_role("button", name="Undo", exact=True).click()
        page.wait_for_function(f"({COUNT_JS})() === 21", timeout=150000, polling=500)
        page.get_by_role("button", name="Redo", exact=True).click()
        page.wait_for_function(f"({COUNT_JS})() === 9", timeout=150000, polling=500)
        # a reload restores the design in progress (kept on the server)
        time.sleep(2)
        page.reload()
        page.wait_for_function(f"({COUNT_JS})() === 9", timeout=150000, polling=500)
        page.wait_for_function("() => document.body.innerText.includes('Your design in progress was opened again')", timeout=60000, polling=500)
        # a shared link opens the same design in another browser (a fresh profile)
        page.get_by_role("tab", name="Files").click()
        page.get_by_role("button", name="Share this design as a link").click()
        page.wait_for_function("() => /\\?design=[0-9a-f]{16}/.test(document.body.innerText)", timeout=60000, polling=500)
        link = re.search(r"(http://\S+\?design=[0-9a-f]{16})", page.inner_text("body")).group(1)
        fresh = browser.new_context(viewport={"width": 1000, "height": 640}).new_page()
        fresh.set_default_timeout(150_000)
        fresh.goto(link)
        fresh.wait_for_function(f"({COUNT_JS})() === 9", timeout=150000, polling=500)
        fresh.wait_for_function("() => document.body.innerText.includes('Opened the shared design')", timeout=60000, polling=500)
        fresh.screenshot(path=str(OUT / "shared_link.png"))
        browser.close()


def test_the_tab_acknowledges_each_pose_it_applied():
    """Playback sends the next pose once the tab has applied the last (``ViewReport.ready``): in a
    real Chromium the page sends each pose's token back after applying what came before it, so
    the poses the server waits on are acknowledged, the newest within a few poses of the last sent."""
    from app.gui.designer import Designer

    designer = Designer.start(port=0)
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
            page = browser.new_page(viewport={"width": 640, "height": 400})
            page.goto(f"http://127.0.0.1:{designer.port}/")
            deadline = time.time() + 150
            while time.time() < deadline and not any(s.view.acks >= 5 for s in list(designer.sessions.values())):
                time.sleep(0.5)
            (session,) = designer.sessions.values()
            assert session.runs >= 1 and session.view.acks >= 5, (session.runs, session.view.acks)
            # it plays on, acknowledged (a software-rendering page here draws 2-3 frames/s, and takes
            # seconds over a new scene's first frames)
            playing_since, acks_since = session.playback.sent, session.view.acks
            deadline = time.time() + 60
            while time.time() < deadline and not (session.playback.sent >= playing_since + 5 and session.view.acks >= acks_since + 5):
                time.sleep(0.5)
            assert session.playback.sent >= playing_since + 5 and session.view.acks >= acks_since + 5
            assert 1 <= session.view.last_acked <= session.view.token
            browser.close()
    finally:
        designer.stop()
