import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
# one compile cache for this run and the servers and CLIs it starts (``formation-designer compile``
# fills it; the browser test alone starts from an empty one, as a new user does)
os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba-cache"))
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
