"""Playback: advance the shown time at a chosen speed, looping over the flight, no faster than
the browser draws, not at all while its tab is hidden, and no more poses at a time than the tab
has taken in (``ViewReport``)."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

log = logging.getLogger(__name__)


HIDDEN = -1.0  # what a hidden tab reports as its frame rate
STALLED_PERIOD = 1.0  # s between poses to a tab that drew no frame in its last report
IN_FLIGHT = 2  # poses sent that the tab has not yet acknowledged, at most (two: one a frame, as it draws)
ACK_TIMEOUT = 5.0  # s without an acknowledgement after which one more pose goes anyway
ACK_POLL = 0.005  # s between looks for an acknowledgement


class ViewReport:
    """What the browser tab says of itself every 2 s and whenever it is hidden or shown: the
    frames it drew per second (``HIDDEN`` while hidden). None until the first report (a tab
    without the reporting script, or the tests' server target): playback then keeps its own pace."""

    def __init__(self) -> None:
        self.fps: float | None = None
        self.reports = 0
        self.token = 0  # the last pose (or scene) sent, each numbered for the tab to acknowledge
        self.acks = 0  # acknowledgements received (none: a tab without the script, or a test's target)
        self.last_acked = 0  # the newest token acknowledged
        self._since = time.monotonic()  # the last pose sent or acknowledgement received

    def report(self, fps: float) -> None:
        self.fps = float(fps)
        self.reports += 1

    def expect(self) -> int:
        """A pose or scene is being sent: the token the tab acknowledges it with once it has
        applied it (the tab applies what it is sent in order, all it holds at its next frame)."""
        self.token += 1
        self._since = time.monotonic()
        return self.token

    def acked(self, token: float) -> None:
        self.acks += 1
        self.last_acked = max(self.last_acked, int(token))
        self._since = time.monotonic()

    def ready(self) -> bool:
        """Whether a pose may go: fewer than ``IN_FLIGHT`` sent and not yet acknowledged (a tab
        that never acknowledges: always), or nothing sent or acknowledged for ``ACK_TIMEOUT`` s.
        A tab busy taking in a large new scene draws no frames; poses sent at the pace of its last
        report would queue behind the scene, and the tab applies every queued pose at its next
        frame: at 5,000 drones they piled up faster than it drew them."""
        if self.acks == 0 or self.token - self.last_acked < IN_FLIGHT:
            return True
        return time.monotonic() - self._since > ACK_TIMEOUT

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
    drawn frame if slower; nothing while the tab is hidden or has not yet taken in the poses
    before (``ViewReport.ready``). Stops on ``stop()`` or when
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
        pause = self.view.period(self.period)
        while not self._stop.wait(pause):
            pause = self.view.period(self.period)
            now = time.perf_counter()
            end = self._end()
            if self._playing() and end is not None and not self.view.hidden:
                if not self.view.ready():  # the tab still takes in the poses before: the next goes as soon as it has
                    pause = ACK_POLL  # (and the time moves on meanwhile, as on a display that drops frames)
                    continue
                t = self._get() + (now - last) * self._speed()
                try:
                    self._set(round(t % end if end > 0 else 0.0, 3))
                except Exception:  # the tab closed under us: nothing left to play to
                    log.info("playback stopped: the view is gone", exc_info=True)
                    return
                self.sent += 1
            last = now
