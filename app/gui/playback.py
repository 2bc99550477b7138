"""Playback: advance the shown time at a chosen speed, looping over the flight, no faster than
the browser draws, and not at all while its tab is hidden (``ViewReport``)."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

log = logging.getLogger(__name__)


HIDDEN = -1.0  # what a hidden tab reports as its frame rate
STALLED_PERIOD = 1.0  # s between poses to a tab that drew no frame in its last report


class ViewReport:
    """What the browser tab says of itself every 2 s and whenever it is hidden or shown: the
    frames it drew per second (``HIDDEN`` while hidden). None until the first report (a tab
    without the reporting script, or the tests' server target): playback then keeps its own pace."""

    def __init__(self) -> None:
        self.fps: float | None = None
        self.reports = 0

    def report(self, fps: float) -> None:
        self.fps = float(fps)
        self.reports += 1

    @property
    def hidden(self) -> bool:
        return self.fps is not None and self.fps < 0

    def period(self, fastest: float) -> float:
        """Seconds between two poses: no shorter than ``fastest`` nor than one drawn frame (a
        visible tab that drew nothing for 2 s gets one a second)."""
        if self.fps is None or self.fps < 0:
            return fastest
        return max(fastest, 1.0 / self.fps) if self.fps > 0 else max(fastest, STALLED_PERIOD)


class Playback:
    """While ``playing()``, move the time by the elapsed wall time × ``speed()`` through
    ``set_time`` (modulo ``end()``), every ``period`` s or, once the tab reports (``view``), every
    drawn frame if slower; nothing while the tab is hidden. Stops on ``stop()`` or when
    ``set_time`` fails (the tab is gone)."""

    def __init__(self, *, playing: Callable[[], bool], speed: Callable[[], float], end: Callable[[], float | None],
                 get_time: Callable[[], float], set_time: Callable[[float], None], period: float = 0.05,
                 view: ViewReport | None = None) -> None:  # fmt: skip
        self._playing, self._speed, self._end, self._get, self._set = playing, speed, end, get_time, set_time
        self.period = period
        self.view = view or ViewReport()
        self.sent = 0  # poses sent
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
        while not self._stop.wait(self.view.period(self.period)):
            now = time.perf_counter()
            end = self._end()
            if self._playing() and end is not None and not self.view.hidden:
                t = self._get() + (now - last) * self._speed()
                try:
                    self._set(round(t % end if end > 0 else 0.0, 3))
                except Exception:  # the tab closed under us: nothing left to play to
                    log.info("playback stopped: the view is gone", exc_info=True)
                    return
                self.sent += 1
            last = now
