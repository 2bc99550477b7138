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
RENDER_JS = "() => { const r = window.__viserTestpoints.rendererInfo.render; return [r.frame, r.calls, r.triangles]; }"


@pytest.fixture(scope="module")
def server():
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", "0", "--gui-port", "0"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    urls = {}
    deadline = time.time() + 90
    while time.time() < deadline and len(urls) < 3:
        line = proc.stdout.readline()
        m = re.search(r"formation-designer (home|designer|API docs):\s+(\S+)", line)
        if m:
            urls[m.group(1)] = m.group(2)
    assert len(urls) == 3, urls
    threading.Thread(target=proc.stdout.read, daemon=True).start()
    yield urls
    proc.terminate()
    proc.wait(10)


def test_designer_in_chromium(server):
    OUT.mkdir(exist_ok=True)
    with sync_playwright() as pw:
        # launch() gives every run a fresh, temporary profile (it refuses --user-data-dir)
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.set_default_timeout(150_000)  # clicks and typing wait for a page busy drawing
        page.goto(server["home"])
        assert "formation-designer" in page.content()
        page.wait_for_function("() => document.getElementById('designer').href.includes(':')", timeout=10000, polling=200)
        page.goto(server["designer"])
        page.wait_for_function(f"({COUNT_JS})() === 21", timeout=150000, polling=500)
        # generous timeouts: software WebGL draws the whole scene on the CPU, and the CI machine is shared
        # pause playback: software WebGL re-renders every pose update, starving the page
        play = page.get_by_text("Play", exact=True).first.locator("xpath=ancestor::*[.//input[@type='checkbox']][1]")
        play.locator("input[type='checkbox']").first.uncheck(force=True)
        # set the N slider through its number box (arrow keys would also steer viser's camera)
        row = page.get_by_text("N drones", exact=True).first.locator("xpath=ancestor::*[.//input[not(@type='hidden')]][1]")
        n_box = row.locator("input:not([type='hidden'])").first
        n_box.fill("23")
        n_box.press("Tab")
        page.wait_for_function(f"({COUNT_JS})() === 23", timeout=150000, polling=500)
        # each tab has its own design: a second tab starts from the default, 21 drones
        other = browser.new_page(viewport={"width": 1000, "height": 700})
        other.set_default_timeout(150_000)
        other.goto(server["designer"])
        other.wait_for_function(f"({COUNT_JS})() === 21", timeout=150000, polling=500)
        other.close()
        page.wait_for_function(f"({COUNT_JS})() === 23", timeout=150000, polling=500)
        # a pole change updates the analysis text
        page.get_by_role("tab", name="Poles").click()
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
        browser.close()
