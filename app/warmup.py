"""Compile the simulators when ``serve`` starts, not when the first browser tab asks for a flight.

numba compiles each simulator on its first use on a machine (then loads it from its cache in
well under a second). :func:`start` has a child process (``python -m app.warmup``, at low
priority) compile them into numba's cache, the linear model first (it compiles in about half the
time, so the designer can show a first picture with it), then the nonlinear one once the first
picture is drawn; the server loads each from the cache as the child reports it. numba compiles
with Python's lock held, so compiling in the server's own process stalled its requests and the
drawing of that picture; in a child it takes the other core. :func:`describe` says, while that
runs, what is being prepared and about how long it takes, so that no wait is silent. Then the
child compiles the loops of the controller options (a planned flight's, integral action, flat
feedforward, a nonlinear flight's estimator measuring at every sample or less often: each its own
compiled loop), so that their first request on a new machine does not wait 15-45 s for numba;
:func:`all_ready` says when everything is. Should the child fail, the server compiles what is
left itself.
"""

from __future__ import annotations

import atexit
import importlib
import os
import subprocess
import sys
import threading
import time

from quadcore import Model, Scenario, run
from quadcore.controller import ControllerConfig

PLANNED = {"takeoff": {"duration": 0.5}}  # a planned flight (take-off, changes, landing) has its own loops

_OPTIONS = (  # (model, controller) of each compiled loop: the defaults, then the controller options'
    (Model.LINEAR, ControllerConfig()),
    (Model.NONLINEAR, ControllerConfig()),
    (Model.NONLINEAR, ControllerConfig(feedforward="flat")),
    (Model.NONLINEAR, ControllerConfig(integral=True)),
    (Model.LINEAR, ControllerConfig(integral=True)),
    (Model.NONLINEAR, ControllerConfig(integral=True, feedforward="flat")),
)
ESTIMATING = {"sensing": {"estimator": {"kind": "observer"}}}  # a nonlinear flight with an estimator has its own loops
# measuring at every sample it flies in the lanes (``quadcore._lanes``), less often in the scalar loop
SPARSE = {"sensing": {"estimator": {"kind": "observer"}, "rate": 25.0}}
# every combination beyond the two defaults, each with and without a plan, and the nonlinear ones
# with an estimator: each is a loop of its own
VARIANTS = (tuple((m, c) for m, c in _OPTIONS[2:]) + tuple((m, c, PLANNED) for m, c in _OPTIONS)
            + tuple((m, c, extra) for m, c in _OPTIONS if m is Model.NONLINEAR
                    for extra in (ESTIMATING, {**PLANNED, **ESTIMATING}, SPARSE, {**PLANNED, **SPARSE})))  # fmt: skip

# seconds to compile on the 2-core development machine, empty cache (the child's linear compile while
# Chromium opens the tab: 6.7-7.8 s; a first nonlinear flight: 12.2-12.5 s)
EXPECTED_S = {Model.NONLINEAR: 12.0, Model.LINEAR: 7.0}

_lock = threading.Lock()
_active = 0  # flights of requests and designer tabs in progress (the options' warm-up waits for none)
_state: dict[Model, str] = {}  # model → "preparing" | "ready"
_since: dict[Model, float] = {}
_thread: threading.Thread | None = None


_first_picture = threading.Event()
_all_done = threading.Event()
FIRST_PICTURE_WAIT_S = 15.0  # the nonlinear compile waits this long at most for the first picture
AFTER_PICTURE_S = 2.0  # and then this long, while the browser draws it (software WebGL on a 2-core machine: 1.5-2 s)
_gui = True  # whether a designer tab will draw a first picture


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
    """Around a user's flight: the warm-up of the options' loops waits until no flight is in
    progress before it compiles the next one (numba compiles one loop at a time, so a request
    that needs a loop waits at most for the one being compiled, not for the whole warm-up)."""
    return _Busy()


def _wait_idle() -> None:
    while True:
        with _lock:
            if _active == 0:
                return
        time.sleep(0.05)


def first_picture_sent() -> None:
    """A designer tab has its first picture: compiling the next model may take the CPU now
    (compiling holds Python's GIL and would slow the drawing of that picture)."""
    _first_picture.set()


def _items() -> list[tuple[str, Scenario]]:
    """What the warm-up flies, in order: a tiny flight of each model, then of each option's loop."""
    out = [(model.value, Scenario(duration=1.0, model=model)) for model in (Model.LINEAR, Model.NONLINEAR)]
    for i, (model, controller, *plan) in enumerate(VARIANTS):
        base = Scenario.from_dict(plan[0]) if plan else Scenario()
        out.append((f"variant {i}", base.with_(duration=1.0, model=model, controller=controller)))
    return out


GO = "go"  # the server tells the child that the first picture is drawn (or waited long enough for it)


def child() -> None:
    """The child process: fly every item (numba compiles it into its cache), printing each key when
    done; after the linear model, wait for the server's ``GO`` (the first picture) on stdin. It
    ends when the server does (its stdin closes)."""
    go = threading.Event()

    def watch() -> None:
        for _line in sys.stdin:
            go.set()
        os._exit(0)  # the server has gone: so does its compiler

    threading.Thread(target=watch, daemon=True).start()
    for key, sc in _items():
        if key == Model.NONLINEAR.value:  # the first picture's model done: the server and the browser come first
            try:
                os.nice(10)
            except OSError:
                pass
            go.wait()
        run(sc)
        print(key, flush=True)


class _Child:
    """The compiling child and what it has reported done; ``None`` where it could not start."""

    def __init__(self) -> None:
        self.done: set[str] = set()
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # where ``app`` is importable from
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p))
        try:
            self.proc: subprocess.Popen[str] | None = subprocess.Popen(
                [sys.executable, "-m", "app.warmup"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL, text=True, env=env)  # fmt: skip
        except OSError:
            self.proc = None
        atexit.register(self.stop)

    def go(self) -> None:
        if self.proc is not None and self.proc.stdin is not None:
            try:
                self.proc.stdin.write(GO + "\n")
                self.proc.stdin.flush()
            except OSError:
                pass

    def wait_for(self, key: str) -> None:
        """Until the child has compiled ``key`` (or ended: then the server compiles it itself)."""
        while self.proc is not None and key not in self.done:
            line = self.proc.stdout.readline() if self.proc.stdout is not None else ""
            if not line:
                self.proc.wait()
                self.proc = None
                break
            self.done.add(line.strip())

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None


PRELOADS = ("control",)  # imported while the child compiles: python-control (the analysis' margins) took the first picture 1 s


def _prepare() -> None:
    kid = _Child()
    for name in PRELOADS:  # the server has nothing else to do meanwhile
        try:
            importlib.import_module(name)
        except ImportError:
            pass
    try:
        for key, sc in _items():
            model = Model(key) if key in (Model.LINEAR.value, Model.NONLINEAR.value) else None
            if model is Model.NONLINEAR:
                if _first_picture.wait(FIRST_PICTURE_WAIT_S) and _gui:
                    time.sleep(AFTER_PICTURE_S)
                kid.go()
            if model is not None:
                with _lock:
                    _state[model], _since[model] = "preparing", time.perf_counter()
            kid.wait_for(key)
            if model is None:
                _wait_idle()
            try:
                run(sc)  # loads the compiled loop (or, without the child, compiles it), the references and the metrics
            finally:  # should it fail, the sessions stop waiting: their own flight then reports the error
                if model is not None:
                    with _lock:
                        _state[model] = "ready"
    finally:
        kid.stop()
        with _lock:  # nothing more is prepared: no one waits for it
            for m in _state:
                _state[m] = "ready"
        _all_done.set()


def all_ready() -> bool:
    """Whether every compiled loop, the options' too, is prepared (True without a warm-up)."""
    with _lock:
        return _thread is None or _all_done.is_set()


def start(*, gui: bool = True) -> threading.Thread:
    """Prepare the linear, then the nonlinear simulator, then the options' loops in a daemon
    thread (once per process). Without a designer (``gui`` False) nothing waits for a first picture."""
    global _thread, _gui
    with _lock:
        if not gui:
            _gui = False
            _first_picture.set()
        if _thread is None:
            for m in (Model.LINEAR, Model.NONLINEAR):
                _state.setdefault(m, "waiting")
            _thread = threading.Thread(target=_prepare, daemon=True, name="warmup")
            _thread.start()
        return _thread


def ready(model: Model | str) -> bool:
    with _lock:
        return _thread is None or _state.get(Model(model)) == "ready"


def wait(model: Model | str, timeout: float = 600.0) -> bool:
    """Block until ``model`` is prepared (True) or ``timeout`` s pass."""
    end = time.perf_counter() + timeout
    while not ready(model):
        if time.perf_counter() > end:
            return False
        time.sleep(0.1)
    return True


def describe(model: Model | str) -> str | None:
    """What the first flight of ``model`` waits for, in words; None when nothing."""
    model = Model(model)
    with _lock:
        state = _state.get(model)
        if _thread is None or state == "ready":
            return None
        waited = time.perf_counter() - _since[model] if state == "preparing" else 0.0
    expected = EXPECTED_S[model]
    return (f"Preparing the {model.value} simulator: numba compiles it for this machine on a first start "
            f"(about {expected:.0f} s on a 2-core machine; {waited:.0f} s so far), later starts load it in under a second.")  # fmt: skip


if __name__ == "__main__":
    child()
