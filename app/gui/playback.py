"""Playback: advance the shown time at a chosen speed, looping over the flight."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

log = logging.getLogger(__name__)


class Playback:
    """Every ``period`` s, while ``playing()``, move the time by the elapsed wall time × ``speed()``
    through ``set_time`` (modulo ``end()``). Stops on ``stop()`` or when ``set_time`` fails (the
    tab is gone)."""

    def __init__(self, *, playing: Callable[[], bool], speed: Callable[[], float], end: Callable[[], float | None],
                 get_time: Callable[[], float], set_time: Callable[[float], None], period: float = 0.05) -> None:  # fmt: skip
        self._playing, self._speed, self._end, self._get, self._set = playing, speed, end, get_time, set_time
        self.period = period
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True, name="playback")
        self._thread.start()

    def stop(self, timeout: float | None = None) -> None:
        self._stop.set()
        if timeout is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _loop(self) -> None:
        last = time.perf_counter()
        while not self._stop.wait(self.period):
            now = time.perf_counter()
            end = self._end()
            if self._playing() and end is not None:
                t = self._get() + (now - last) * self._speed()
                try:
                    self._set(round(t % end if end > 0 else 0.0, 3))
                except Exception:  # the tab closed under us: nothing left to play to
                    log.info("playback stopped: the view is gone", exc_info=True)
                    return
            last = now
