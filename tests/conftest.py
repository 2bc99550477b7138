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
