"""The benchmarks' headless Chromium: the flags that work on a machine without a GPU (Debian's
``chromium``, software WebGL). ``tests/test_browser.py`` keeps its own copy: tests do not import
the benchmarks."""

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip
