"""The server's memory handed back once its work is done.

A flight allocates its arrays in the C heap (numpy's and numba's), from whichever thread flies
it: the API's worker threads, a designer tab's, the sweep engine's. glibc gives the threads
heaps of their own ("arenas", up to eight per core), keeps what is freed in the heap it came
from, and those heaps end up cut into pieces that the next flights, on other threads, do not
reuse: after
three rounds of 50 concurrent requests, a sweep and three designer tabs the server held
160-260 MB of free heap (``benchmarks/bench_load.py``; its resident size grew 40-60 %).

So ``serve`` keeps one heap (:func:`configure`, set before its first thread starts) and every
piece of work holds :func:`working` while it runs (a closed designer tab counts as work ended:
:func:`released`); a second after the last one leaves, one thread collects Python's cycles (a
closed tab's session is one; ~0.15 s) and gives the heap's free pages back to the system
(``malloc_trim``). One heap: with a second one the server held 9-15 % more after the load than
at its start (4-5 % without designer tabs), with one 6 % (2 %), its answers as fast
(``bench_load``, same minutes). (What ``malloc_trim`` left of the second heap is measured, not
understood: in a small test it hands a thread's heap back too.)
Elsewhere than glibc only the collection is done.
"""

from __future__ import annotations

import ctypes
import gc
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager

ARENAS = 1  # C heaps for the process's threads (glibc's default: 8 per core): the main one alone
IDLE_S = 1.0  # s without work before the heaps are trimmed
_M_ARENA_MAX = -8  # mallopt's parameter number (malloc.h)

try:  # glibc (Linux)
    _libc = ctypes.CDLL("libc.so.6")
    _trim: Callable[[int], int] | None = _libc.malloc_trim
    _mallopt: Callable[[int, int], int] | None = _libc.mallopt
except (OSError, AttributeError):  # pragma: no cover - not glibc
    _trim = _mallopt = None


def configure() -> None:
    """At most ARENAS C heaps for the threads started from now on (call before they start)."""
    if _mallopt is not None:
        _mallopt(_M_ARENA_MAX, ARENAS)


class Janitor:
    """Counts the work in progress; IDLE_S after the count falls to zero (and none began since),
    calls ``trim`` once, on its own thread."""

    def __init__(self, trim: Callable[[], object], idle_s: float = IDLE_S) -> None:
        self.trim, self.idle_s = trim, idle_s
        self._lock = threading.Lock()
        self._active = 0
        self._last_end = 0.0
        self._due = threading.Event()  # work has ended since the last trim
        self._thread: threading.Thread | None = None

    @contextmanager
    def working(self) -> Iterator[None]:
        with self._lock:
            self._active += 1
        try:
            yield
        finally:
            with self._lock:
                self._active -= 1
                self._last_end = time.monotonic()
                if self._active == 0:
                    self._due.set()
                    if self._thread is None:
                        self._thread = threading.Thread(target=self._loop, name="memory-janitor", daemon=True)
                        self._thread.start()

    def _loop(self) -> None:
        while self._due.wait():
            with self._lock:  # (cleared under the lock that sets it: no end of work is missed)
                if self._active:
                    self._due.clear()  # the end of that work sets it again
                    continue
                wait = self.idle_s - (time.monotonic() - self._last_end)
                if wait <= 0:
                    self._due.clear()
            if wait > 0:
                time.sleep(wait)
            else:
                self.trim()


def _collect_and_trim() -> None:
    gc.collect()  # (a closed designer tab's session is freed by the cycle collector: its arrays with it)
    if _trim is not None:
        _trim(0)


_janitor = Janitor(_collect_and_trim)


def working() -> AbstractContextManager[None]:
    """Around a flight, a search or a sweep: the heaps are trimmed once none is left."""
    return _janitor.working()


def released() -> None:
    """Something large was let go outside a flight (a designer tab closed): trim as after work."""
    with _janitor.working():
        pass
