import atexit
import os
import pathlib
import shutil
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
# one compile cache for this run and the servers and CLIs it starts (``formation-designer compile``
# fills it; the browser test alone starts from an empty one, as a new user does)
os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba-cache"))
# the servers the tests start keep their sweep jobs in a folder of this run's, not the user's
if "FORMATION_DESIGNER_DATA" not in os.environ:
    os.environ["FORMATION_DESIGNER_DATA"] = tempfile.mkdtemp(prefix="formation-designer-data-")
    atexit.register(shutil.rmtree, os.environ["FORMATION_DESIGNER_DATA"], True)
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
SCENARIOS = ROOT / "scenarios"


def wait_until(pred, timeout: float = 30.0) -> bool:
    """Poll ``pred`` until true or ``timeout`` s have passed."""
    import time

    end = time.time() + timeout
    while time.time() < end:
        if pred():
            return True
        time.sleep(0.02)
    return bool(pred())


# The suite runs in two processes (pytest-xdist, ``-n 2`` in ``pyproject.toml``), a file's tests in
# one (its module fixtures, servers among them, start once). The tests that keep both cores busy for
# minutes (a real Chromium rendering in software, schemathesis against a real server) run one after
# another in one process, first (xdist would put a group of few tests last), beside the rest in the
# other. ``-n 0`` runs everything in this process.
HEAVY = {"test_api_schema.py", "test_browser.py"}


def pytest_collection_modifyitems(config, items):
    import pytest

    items.sort(key=lambda item: item.path.name not in HEAVY)  # (stable)
    for item in items:
        name = item.path.name
        item.add_marker(pytest.mark.xdist_group("heavy" if name in HEAVY else name))
