"""A latest-wins worker: jobs are handed in faster than they run; only the newest one waiting
is run, and a result is dropped if a newer job arrived while it ran. Needs no viser."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any, Generic, TypeVar

Job = TypeVar("Job")
Result = TypeVar("Result")


class LatestWins(Generic[Job, Result]):
    """Run ``work(job)`` on a thread for the latest submitted job; hand the result to
    ``deliver(job, result)`` unless a newer job is already waiting; ``failed(job, exc)`` on an
    exception (the worker lives on)."""

    def __init__(self, work: Callable[[Job], Result], deliver: Callable[[Job, Result], None],
                 failed: Callable[[Job, BaseException], None], *, name: str = "latest-wins") -> None:  # fmt: skip
        self._work, self._deliver, self._failed = work, deliver, failed
        self._cv = threading.Condition()
        self._pending: list[Job] = []  # at most one
        self._closed = False
        self.submitted = 0
        self.delivered = 0
        self.dropped = 0
        self._busy = False
        self._thread = threading.Thread(target=self._loop, daemon=True, name=name)
        self._thread.start()

    def submit(self, job: Job) -> None:
        """Queue ``job``, replacing any job still waiting."""
        with self._cv:
            if self._pending:
                self.dropped += 1
            self._pending[:] = [job]
            self.submitted += 1
            self._cv.notify()

    def newer_waiting(self) -> bool:
        with self._cv:
            return bool(self._pending)

    def idle(self) -> bool:
        """Nothing waiting and nothing running."""
        with self._cv:
            return not self._pending and not self._busy

    def close(self, timeout: float | None = None) -> None:
        with self._cv:
            self._closed = True
            self._pending.clear()
            self._cv.notify()
        if timeout is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    def _loop(self) -> None:
        while True:
            with self._cv:
                while not self._pending and not self._closed:
                    self._cv.wait()
                if self._closed:
                    return
                job = self._pending.pop()
                self._busy = True
            try:
                try:
                    result = self._work(job)
                except Exception as exc:  # one bad job must not kill the worker
                    self._failed(job, exc)
                    continue
                if self.newer_waiting():  # a newer design is waiting: this result is stale
                    self.dropped += 1
                    continue
                try:
                    self._deliver(job, result)
                except Exception as exc:  # nor one that fails to draw: it is said, the next one comes
                    self._failed(job, exc)
                    continue
                self.delivered += 1
            finally:
                with self._cv:
                    self._busy = False


def one_at_a_time(busy: threading.Lock, button: Any, panel: Any, work: Callable[[], None], *, name: str,
                  enabled_after: Callable[[], bool] = lambda: True) -> threading.Thread | None:  # fmt: skip
    """Run a search's ``work`` on its own thread, one at a time (``busy``), its ``button``
    disabled meanwhile; an exception is said in ``panel`` (the design stays). None while one runs."""
    if not busy.acquire(blocking=False):
        return None
    button.disabled = True

    def body() -> None:
        try:
            work()
        except Exception as exc:  # noqa: BLE001 - the panel says what went wrong
            panel.content = f"**The search failed**: {type(exc).__name__}: {exc}"
        finally:
            button.disabled = not enabled_after()
            busy.release()

    th = threading.Thread(target=body, daemon=True, name=name)
    th.start()
    return th
