"""Leaves handed to a loop as first-class functions: compiled once each, apart from the loops,
and on a first start two at a time.

A loop that calls a compiled function by name links that function's code into its own, and LLVM
optimises and compiles the whole again: the nonlinear loop's module held a second copy of every
leaf (28,464 lines of LLVM IR, 5,666 of them the loop's own), and optimising and compiling it
was about a quarter of a first flight's compile. A :class:`Leaf` is instead a function *value*
(numba's first-class function type, ``types.FunctionType``): the loop is compiled against the
leaf's signature alone and calls it through its address, so the loop and each leaf compile
independently of one another, each cached on its own.

Being independent, they can compile at the same time: :func:`compile_beside` has a helper
process compile some leaves (into numba's cache, which the two processes share) while this
process compiles the loop and the others; the leaves either may compile (``shared``: the last
ones the flight needs, and its measures) go to whichever is free first, each claimed by creating
a file of its name in a folder both know (``O_EXCL``: one of them succeeds). It starts the helper
only when a tiny function (``PROBE``) was not in the cache (a first start); on a warm cache
everything loads here.

Of numba this uses only what it documents: first-class function types (``types.FunctionType``)
and the wrapper address protocol (``types.WrapperAddressProtocol``: a leaf is a function value
whose C-callable address numba asks for when a loop is called with it), a leaf's code compiled as
a C callback (``numba.cfunc``: its ``address``), and ``typeof_impl`` of its extension API. The
measures, which Python calls (:class:`PythonLeaf`), compile through their dispatcher (``compile``),
which says whether it compiled or loaded them in its statistics (``stats``).

A leaf's call is an indirect call, once per block and stage: next to nothing beside the
arithmetic over a block's lanes. Handing the loop its eight leaves costs about 29 µs at each
call of the loop (numba's unboxing of a function value: it unpickles the signature and asks this
object for its address; a flight calls the loop once a thread).

:class:`External` hands a loop a function of the C library the same way, and :class:`Barrier`
is POSIX's barrier for the threads of one flight inside compiled code: a stepwise coupled flight
(``simulate``'s runs too large for a block) flies each thread's drones in one call of the loop,
the threads meeting after each step (about 8 µs a step on two cores, against about 100 µs for a
call of the loop a step and thread from Python).
"""

from __future__ import annotations

import atexit
import ctypes
import importlib
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

import numba as nb
import numpy as np
from numba.core import types
from numba.extending import typeof_impl

HELPER_TIMEOUT_S = 300.0  # s a leaf waits for the helper compiling it (~10 s on two cores) before it compiles it itself
_DECLARED: dict[str, Leaf] = {}  # every leaf, by its name (``module:function``)
_unclaimed: list[Leaf] = []  # the shared leaves this process may claim while it waits for the helper (:func:`compile_beside`)


LeafType = types.FunctionType
"""(The leaves' own type until they became numba's plain function values: the keys of compile
caches written before name it, and numba unpickles a cache's index before it finds it stale, so
without this name a ``git pull`` onto an old cache failed every flight.)"""


class FunctionValue(types.WrapperAddressProtocol):
    """A function value a loop calls at ``address`` with signature ``sig`` (``type``: numba's
    ``types.FunctionType``): numba asks for both through the wrapper address protocol at each call
    of a loop."""

    address: int
    sig: Any
    type: types.FunctionType

    def __wrapper_address__(self) -> int:
        return self.address

    def signature(self) -> Any:
        return self.sig


@typeof_impl.register(FunctionValue)
def _typeof_function_value(val: FunctionValue, c: Any) -> types.FunctionType:
    return val.type  # (numba's typeof of a function value builds its type anew at every call of a loop)


class Leaf(FunctionValue):
    """A function (an ``njit`` dispatcher's, with its options) as a first-class function of
    signature ``sig`` (``type``: numba's ``types.FunctionType``), compiled as a C callback
    (``numba.cfunc``; into numba's cache where ``cache``). Compiled, or loaded from the cache, the
    first time its address is asked for (when a loop is first called with it); where
    :func:`compile_beside` started a helper that compiles it, once the helper has compiled it (or
    has ended). The dispatcher stays callable from Python (tests) and compiles apart."""

    def __init__(self, dispatcher: Any, sig: Any, cache: bool = True) -> None:
        self.dispatcher, self.sig, self.cache = dispatcher, sig, cache
        self.name = f"{dispatcher.py_func.__module__}:{dispatcher.py_func.__name__}"
        _DECLARED[self.name] = self
        self.type = types.FunctionType(sig)
        self.compiled_here: bool | None = None  # after it is compiled: whether here (else loaded from the cache)
        self.helper: subprocess.Popen[bytes] | None = None  # the helper that compiles it (or may, if shared)
        self.board: str | None = None  # the helper's folder of claims and of leaves done (:func:`compile_beside`)
        self.shared = False  # whether this process may claim it
        self._address: int | None = None
        self._lock = threading.Lock()

    def claim(self) -> bool:
        """Whether this process compiles it (where a helper may): a shared leaf that the helper has
        not claimed first, claimed now (its name created in ``board``, exclusively)."""
        if not self.shared or self.board is None:
            return False
        try:
            os.close(os.open(os.path.join(self.board, self.name), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return False  # the helper's
        except OSError:
            pass  # (no folder: compiled here)
        self.helper = None
        return True

    def _wait(self) -> None:
        """Wait until the helper has compiled it (or ended, or hung past ``HELPER_TIMEOUT_S``: then
        it is killed), claiming and compiling meanwhile the shared leaves it has not begun."""
        assert self.helper is not None
        done = os.path.join(self.board, self.name + ".done") if self.board is not None else None
        deadline = time.monotonic() + HELPER_TIMEOUT_S
        while self.helper.poll() is None and not (done is not None and os.path.exists(done)):
            try:
                leaf = _unclaimed.pop(0)  # (another thread may have taken the last)
            except IndexError:
                leaf = None
            if leaf is not None:
                leaf.compile_if_claimed()
            elif time.monotonic() > deadline:
                self.helper.kill()
                self.helper.wait()
            else:
                time.sleep(0.005)

    def compile_if_claimed(self) -> None:
        """Compile it here if no other thread of this process is at it (its lock is free) and this
        process claims it (a shared leaf the helper has not begun); else leave it to them. (The
        helper's process and this one's threads each settle a leaf's claim under its lock.)"""
        if self._lock.acquire(blocking=False):
            try:
                if self._address is None and self.helper is not None and self.claim():
                    self._compile()
            finally:
                self._lock.release()

    def compile(self) -> bool:
        """Compile it here (or load it from the cache); True if it was compiled (not in the cache)."""
        with self._lock:
            if self._address is not None:
                return False
            if self.helper is not None and not self.claim():  # (should the helper fail or hang, it is compiled here)
                self._wait()
            return self._compile()

    def _compile(self) -> bool:
        options = {key: value for key, value in self.dispatcher.targetoptions.items() if key != "nopython"}
        callback = nb.cfunc(self.sig, cache=self.cache, **options)(self.dispatcher.py_func)  # (compiled, or loaded, here)
        self._address = callback.address  # its C-callable code
        self.compiled_here = callback.cache_hits == 0
        return self.compiled_here

    @property
    def address(self) -> int:  # type: ignore[override]  # (a property: compiled when first asked for)
        """The address of its compiled C-callable code (what the loop calls)."""
        if self._address is None:
            self.compile()
        assert self._address is not None
        return self._address


class PythonLeaf(Leaf):
    """A leaf that Python calls (its dispatcher, for the arrays of a whole flight: the measures),
    not a loop: compiled as the dispatcher's version for ``sig``, apart and perhaps in the helper
    as the loops' leaves are; it has no address for a loop."""

    def _compile(self) -> bool:
        args = self.sig.args
        self.dispatcher.compile(args)
        self._address = 0  # (compiled: it is called through its dispatcher, not at an address)
        self.compiled_here = self.dispatcher.stats.cache_misses[args] > 0
        return self.compiled_here


class External(FunctionValue):
    """A C function of this process (the C library's), called by a loop as a leaf of signature
    ``sig``: nothing to compile."""

    def __init__(self, address: int, sig: Any) -> None:
        self.address, self.sig, self.type = address, sig, types.FunctionType(sig)


try:
    _libc: Any = ctypes.CDLL(None)  # (this process's C library: POSIX threads where it has them)
    _barrier_wait = ctypes.cast(_libc.pthread_barrier_wait, ctypes.c_void_p).value
except (AttributeError, OSError, TypeError):  # (no POSIX barriers: macOS, Windows)
    _barrier_wait = None

BARRIER_WAIT = None if _barrier_wait is None else External(_barrier_wait, types.int32(types.intp))
"""POSIX's ``pthread_barrier_wait(pthread_barrier_t *)``, the barrier's address as an integer; None
where the C library has no barriers (a flight that needs one then flies in one thread)."""


class Barrier:
    """A barrier for ``count`` threads inside compiled code: a ``pthread_barrier_t`` in memory this
    object holds, at :attr:`address`; a loop's thread waits at it by calling ``BARRIER_WAIT`` with
    the address (every thread must, the same number of times). A context manager: destroyed on exit."""

    def __init__(self, count: int) -> None:
        if BARRIER_WAIT is None:
            raise OSError("this C library has no POSIX barriers")
        self._memory = np.zeros(16, dtype=np.int64)  # (128 bytes: glibc's barrier takes 32)
        self.address = int(self._memory.ctypes.data)
        rc = _libc.pthread_barrier_init(ctypes.c_void_p(self.address), None, ctypes.c_uint(count))
        if rc != 0:
            raise OSError(rc, f"pthread_barrier_init failed for {count} threads")

    def __enter__(self) -> Barrier:
        return self

    def __exit__(self, *exc: object) -> None:
        _libc.pthread_barrier_destroy(ctypes.c_void_p(self.address))


@nb.njit(cache=True)
def _probe(x):
    return x


PROBE = Leaf(_probe, types.int64(types.int64))
"""Compiled first by :func:`compile_beside`, in well under a second: not in the cache, a first start."""


def compile_beside(here: tuple[Leaf, ...], helper: tuple[Leaf, ...], shared: tuple[Leaf, ...] = ()) -> None:
    """Where ``PROBE`` was not in the cache (a first start) and there are two cores, start a helper
    process that compiles the ``helper`` leaves and then those of ``shared`` this process has not
    claimed; compile the ``here`` leaves here. A leaf the helper compiles is loaded from the cache
    when it is first asked for, once the helper has marked it done; while this process waits for
    one, it claims and compiles the ``shared`` leaves the helper has not begun, in their order.
    (The board: a temporary folder of claims, a file for each leaf's name, and ``name.done``.)"""
    if PROBE.compile() and helper and (os.cpu_count() or 1) >= 2:
        board = tempfile.mkdtemp(prefix="quadcore-leaves-")
        atexit.register(shutil.rmtree, board, ignore_errors=True)  # (the helper removes it as it ends)
        names, later = [leaf.name for leaf in helper], [leaf.name for leaf in shared]
        package = __name__.split(".")[0]
        folder = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the package's
        # the package's folder as a bare package, without its ``__init__`` (which imports the whole
        # core: scipy, python-control, 0.4 s); the engine needs none of it
        code = (f"import sys, types; p = types.ModuleType({package!r}); p.__path__ = [{folder!r}]; sys.modules[{package!r}] = p; "
                f"from {__name__} import compile_named; compile_named({names!r}, {later!r}, {board!r})")  # fmt: skip
        try:  # (what it fails to compile is compiled here: its errors show here)
            proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        except OSError:
            proc = None
        if proc is not None:
            for leaf in helper + shared:
                leaf.helper, leaf.board, leaf.shared = proc, board, leaf in shared
            _unclaimed.extend(shared)
    for leaf in here:
        leaf.compile()


def compile_named(names: list[str], shared: list[str] = [], board: str | None = None) -> None:  # noqa: B006 (read only)
    """The helper's work: compile the leaves ``names`` (``module:function``, :attr:`Leaf.name`),
    then each of ``shared`` it claims, on ``board`` (:func:`compile_beside`), marking each done
    there; then remove the board (what is asked for after that loads, or compiles, there)."""
    try:
        for name in names + shared:
            importlib.import_module(name.partition(":")[0])  # (declares its leaves)
            leaf = _DECLARED[name]
            leaf.board, leaf.shared = board, name in shared
            if name in names or leaf.claim():
                leaf.compile()
                if board is not None:
                    open(os.path.join(board, name + ".done"), "w").close()
    finally:
        if board is not None:
            shutil.rmtree(board, ignore_errors=True)
