"""The benchmarks' headless Chromium: the flags that work on a machine without a GPU (Debian's
``chromium``, software WebGL), and how a page times what it shows. ``tests/test_browser.py`` keeps
its own copy of the flags: tests do not import the benchmarks."""

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip

# ``(times, key)``: records in ``times[key]`` the wall-clock ms (``Date.now()``, the same clock as
# Python's ``time.time()``) of the second animation frame from now, the frame that paints what the
# page has now; ``null`` meanwhile, once per key. Timed in the page: the test tool's own polling
# runs on the page's timers, which the software renderer's back-to-back frames starve (it saw a
# change about a second after the page had it), while animation frames are the frames themselves
MARK_PAINTED_JS = """(times, key) => { if (key in times) return; times[key] = null;
  requestAnimationFrame(() => requestAnimationFrame(() => { times[key] = Date.now(); })); }"""
