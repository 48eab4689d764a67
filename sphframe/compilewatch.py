"""Noticing numba compile: the first run after an install or upgrade compiles every kernel.

The kernels are ``@njit(cache=True)``: a run loads them from numba's cache, except the first
one after sphframe, a plugin or numba changed (or with an empty ``NUMBA_CACHE_DIR``), which
compiles them, for up to a minute. numba fires the event ``numba:compile``
(:mod:`numba.core.event`) around a real compile only, never around a load from the cache
(``Dispatcher.compile`` returns the cached overload before it), so a listener sees exactly
the compiles. :class:`CompileWatch` counts them, knows which kernel is being compiled, and
groups them into *phases*: a phase opens with the first compile and closes at the end of the
first time step that compiled nothing. The :class:`~sphframe.recorder.Recorder` shows it.
"""

from __future__ import annotations

import threading
import time

from numba.core import event as _event

KIND = "numba:compile"


def kernel_name(dispatcher) -> str:
    """'sphframe_isph.sbp.solve_columns': the module and name of a compiled function."""
    fn = getattr(dispatcher, "py_func", None)
    if fn is None:
        return str(dispatcher)
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', '?')}"


def _own(name: str) -> bool:
    """Whether a compiled function is numba's own (``np.max`` and the like in a kernel)."""
    return name.startswith("numba.")


class _Listener(_event.Listener):
    def __init__(self, watch):
        self.watch = watch

    def on_start(self, event):
        self.watch._started(event)

    def on_end(self, event):
        self.watch._ended(event)


class CompileWatch:
    """What numba compiles in this thread while :meth:`start`-ed.

    ``events`` counts every compile (numba's own functions inside a kernel included),
    ``kernels`` the open phase's kernels (sphframe's and the plugins'), ``current`` is the
    kernel being compiled now (or the last one). ``opened`` (if set) is called when a phase
    opens. The listener runs inside numba's compiler: it never raises and does little.
    """

    def __init__(self):
        self._thread = threading.get_ident()
        self._listener = _Listener(self)
        self.listening = False
        self.depth = 0
        self.events = 0
        self.kernels = 0
        self.current = None
        self.phase_t0 = None      # wall time [perf_counter s] the open phase began, or None
        self._done_s = 0.0        # inside completed outermost compiles, this run [s]
        self._phase_from_s = 0.0  # seconds() when the open phase began
        self._outer_t0 = None
        self._names = []
        self.opened = None

    # ------------------------------------------------------------------ listening
    def start(self) -> "CompileWatch":
        if not self.listening:
            _event.register(KIND, self._listener)
            self.listening = True
        return self

    def close(self) -> None:
        if self.listening:
            self.listening = False
            try:
                _event.unregister(KIND, self._listener)
            except ValueError:
                pass

    def _started(self, event) -> None:
        try:
            if threading.get_ident() != self._thread:
                return
            now = time.perf_counter()
            name = kernel_name((event.data or {}).get("dispatcher"))
            self.events += 1
            if self.depth == 0:
                self._outer_t0 = now
            self.depth += 1
            self._names.append(name)
            if not _own(name):
                self.kernels += 1
                self.current = name
            elif self.current is None:
                self.current = name
            if self.phase_t0 is None:
                self.phase_t0 = now
                self._phase_from_s = self._done_s
                if self.opened is not None:
                    self.opened()
        except Exception:   # noqa: BLE001 - a notice must never break a compile
            pass

    def _ended(self, event) -> None:
        try:
            if threading.get_ident() != self._thread or self.depth == 0:
                return
            self.depth -= 1
            if self._names:
                self._names.pop()
            own = [n for n in self._names if not _own(n)]
            if own:
                self.current = own[-1]   # back in the kernel that called it
            if self.depth == 0 and self._outer_t0 is not None:
                self._done_s += time.perf_counter() - self._outer_t0
                self._outer_t0 = None
        except Exception:   # noqa: BLE001
            pass

    # ------------------------------------------------------------------ phases
    def seconds(self) -> float:
        """Time spent compiling in this run so far [s], the compile going on included."""
        t0 = self._outer_t0
        return self._done_s + (time.perf_counter() - t0 if t0 is not None else 0.0)

    @property
    def compiling(self) -> bool:
        """Whether a phase of compiling is open."""
        return self.phase_t0 is not None

    def phase_s(self) -> float:
        """Time spent compiling in the open phase so far [s] (0 when none is open)."""
        return self.seconds() - self._phase_from_s if self.phase_t0 is not None else 0.0

    def close_phase(self) -> tuple[int, float]:
        """End the open phase: ``(kernels compiled, seconds compiling)``."""
        out = (self.kernels, self.phase_s())
        self.phase_t0, self.kernels, self.current = None, 0, None
        return out


class Ticker:
    """A daemon thread calling ``fn`` every ``every_s`` seconds until :meth:`stop`: it
    refreshes a line while the main thread is inside numba's compiler (which releases the GIL
    in LLVM, so the thread runs while one large kernel compiles for seconds)."""

    def __init__(self, fn, every_s: float = 0.5):
        self._fn, self._every = fn, every_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sphframe-compile-notice",
                                        daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.wait(self._every):
            try:
                self._fn()
            except Exception:   # noqa: BLE001 - a display glitch must not end the thread
                pass

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
