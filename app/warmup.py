"""Compile the flight engine when ``serve`` starts, not when the first browser tab asks for a flight.

numba compiles each of the engine's loops (``quadcore.compile.ITEMS``: one per model, the
flight's measures and downwash's wakes) on its first use on a machine, then loads it from its
cache in well under a second. :func:`start` has a child process (``python -m app.warmup``)
compile them into numba's cache in that order, the server loading each from the cache as the
child reports it: the nonlinear loop first (on two cores in two processes, the measures too,
``quadcore.engine.leaves``), then, at the lowest priority (behind the server's flights and the
browser drawing the first picture), the linear loop and the wakes. Should the linear loop be ready
first, the designer shows the linear flight meanwhile. numba compiles with Python's lock held, so
compiling in the server's own process would stall its requests; in a child it takes a core of
its own. :func:`describe` says, while that runs, what is being prepared and about how long it
takes, so that no wait is silent; :func:`all_ready` says when everything is. Should the child
fail, the server compiles what is left itself.
"""

from __future__ import annotations

import atexit
import importlib
import os
import subprocess
import sys
import threading
import time

from quadcore import Model
from quadcore.compile import ITEMS, compile_all

# seconds to compile on the 2-core development machine, empty cache (measured: benchmarks/bench_first_start.py)
EXPECTED_S = {"nonlinear loop": 10.0, "linear loop": 5.0, "flight measures": 1.0, "wakes": 4.0}
LOOP_OF = {Model.NONLINEAR: "nonlinear loop", Model.LINEAR: "linear loop"}
FIRST_PICTURE = ("nonlinear loop", "flight measures")  # what the designer's default design needs (ITEMS' first two)

_lock = threading.Lock()
_active = 0  # flights of requests and designer tabs in progress
_state: dict[str, str] = {}  # item → "waiting" | "preparing" | "ready"
_since: dict[str, float] = {}
_thread: threading.Thread | None = None
_all_done = threading.Event()


class _Busy:
    def __enter__(self) -> None:
        global _active
        with _lock:
            _active += 1

    def __exit__(self, *exc: object) -> None:
        global _active
        with _lock:
            _active -= 1


def busy() -> _Busy:
    """Around a user's flight (the API's bounded runs count them)."""
    return _Busy()


def child() -> None:
    """The child process: compile every item (numba compiles it into its cache), printing each name
    and its seconds when done. It ends when the server does (its stdin closes)."""

    def watch() -> None:
        for _line in sys.stdin:
            pass
        os._exit(0)  # the server has gone: so does its compiler

    threading.Thread(target=watch, daemon=True).start()
    for name, seconds in compile_all(tuple(sys.argv[1:]) or None):
        print(f"{name}\t{seconds:.2f}", flush=True)
        if name == FIRST_PICTURE[-1] and hasattr(os, "nice"):  # the rest yields the cores to the server and the browser
            os.nice(19)


class _Child:
    """A compiling child (of the items ``names``) and what it has reported done; ``proc`` None where
    it could not start."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.done: set[str] = set()
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # where ``app`` is importable from
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p))
        try:
            self.proc: subprocess.Popen[str] | None = subprocess.Popen(
                [sys.executable, "-m", "app.warmup", *names], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL, text=True, env=env)  # fmt: skip
        except OSError:
            self.proc = None
        atexit.register(self.stop)

    def wait_for(self, name: str) -> None:
        """Until the child has compiled ``name`` (or ended: then the server compiles it itself)."""
        while self.proc is not None and name not in self.done:
            line = self.proc.stdout.readline() if self.proc.stdout is not None else ""
            if not line:
                self.proc.wait()
                self.proc = None
                break
            self.done.add(line.split("\t")[0].strip())

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None


PRELOADS = ("control",)  # imported while the child compiles: python-control (the analysis' margins) took the first picture 1 s


def _prepare() -> None:
    names = tuple(name for name, _go in ITEMS)
    kid = _Child(names)
    for module in PRELOADS:  # the server has nothing else to do meanwhile
        try:
            importlib.import_module(module)
        except ImportError:
            pass
    go_by_name = dict(ITEMS)

    try:
        for name in names:
            with _lock:
                _state[name], _since[name] = "preparing", time.perf_counter()
            kid.wait_for(name)
            try:
                go_by_name[name]()  # loads the compiled loop from the cache (or, without the child, compiles it)
            finally:  # should it fail, the sessions stop waiting: their own flight then reports the error
                with _lock:
                    _state[name] = "ready"
    finally:
        kid.stop()
        with _lock:  # nothing more is prepared: no one waits for it
            for name in _state:
                _state[name] = "ready"
        _all_done.set()


def all_ready() -> bool:
    """Whether every compiled loop is prepared (True without a warm-up)."""
    with _lock:
        return _thread is None or _all_done.is_set()


def start() -> threading.Thread:
    """Prepare the engine's loops in a daemon thread (once per process)."""
    global _thread
    with _lock:
        if _thread is None:
            for name, _go in ITEMS:
                _state.setdefault(name, "waiting")
            _thread = threading.Thread(target=_prepare, daemon=True, name="warmup")
            _thread.start()
        return _thread


def ready(model: Model | str) -> bool:
    name = LOOP_OF[Model(model)]
    with _lock:
        return _thread is None or (_state.get(name) == "ready" and _state.get("flight measures", "ready") == "ready")


def wait(model: Model | str, timeout: float = 600.0) -> bool:
    """Block until ``model``'s loop is prepared (True) or ``timeout`` s pass."""
    end = time.perf_counter() + timeout
    while not ready(model):
        if time.perf_counter() > end:
            return False
        time.sleep(0.1)
    return True


def preparing_for(model: Model | str) -> float:
    """Seconds the loop of ``model`` has been preparing (0 when it waits its turn or is ready)."""
    name = LOOP_OF[Model(model)]
    with _lock:
        return time.perf_counter() - _since[name] if _thread is not None and _state.get(name) == "preparing" else 0.0


def describe(model: Model | str) -> str | None:
    """What the first flight of ``model`` waits for, in words; None when nothing."""
    model = Model(model)
    name = LOOP_OF[model]
    with _lock:
        if _thread is None or _state.get(name) == "ready":
            return None
        state = _state.get(name)
        waited = time.perf_counter() - _since[name] if state == "preparing" else 0.0
    return (f"Preparing the {model.value} simulator: numba compiles it for this machine on a first start "
            f"(about {EXPECTED_S[name]:.0f} s on a 2-core machine; {waited:.0f} s so far), later starts load it in under a second.")  # fmt: skip


if __name__ == "__main__":
    child()
