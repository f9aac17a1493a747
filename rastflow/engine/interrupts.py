"""Signals held while compiled code runs.

A signal that arrives while a numba function runs is handled by Python as soon as Python code
runs again. That can be *inside* numba's boxing of the function's results (boxing an array
may unpickle its dtype, which runs Python code): the ``KeyboardInterrupt`` raised there leaves
a result tuple with a missing element, and CPython then reports a ``SystemError`` or, when the
caller unpacks the tuple, crashes (a segmentation fault, measured on the compiled dopri5 loop
with numba 0.6x). So during a run, :func:`hold_signals` replaces the Python handlers of
SIGINT, SIGTERM and SIGHUP with one that, inside a ``with SHIELD:`` block around a compiled
call, only notes the signal; the previous handler (``KeyboardInterrupt``, or the CLI's
:class:`~rastflow.errors.Interrupted`) is called as the block ends. Outside such blocks the
previous handler is called at once.

The state is per process, as signal handlers are, and only the main thread counts: Python
runs handlers there, and a compiled call in another thread (a Dask worker thread) neither
holds nor delivers a signal.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_MAIN = threading.main_thread().ident
_HELD = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


class _Shield:
    """Counts the compiled calls in progress; holds the first signal that arrives in one."""

    def __init__(self) -> None:
        self.depth = 0
        self.pending: int | None = None
        self.previous: dict[int, object] = {}

    def __enter__(self) -> _Shield:
        if threading.get_ident() == _MAIN:     # handlers run in the main thread only
            self.depth += 1
        return self

    def __exit__(self, *exc) -> None:
        if threading.get_ident() != _MAIN:
            return
        self.depth -= 1
        if self.depth == 0 and self.pending is not None:
            signum, self.pending = self.pending, None
            if exc[0] is None or not issubclass(exc[0], KeyboardInterrupt):
                self.deliver(signum)

    def handler(self, signum: int, frame) -> None:
        if self.depth:
            if self.pending is None:
                self.pending = signum
            return
        self.deliver(signum, frame)

    def deliver(self, signum: int, frame=None) -> None:
        previous = self.previous.get(signum)
        if callable(previous):
            previous(signum, frame)          # raises KeyboardInterrupt or Interrupted
        elif signum == signal.SIGINT:
            raise KeyboardInterrupt


SHIELD = _Shield()


@contextmanager
def hold_signals() -> Iterator[None]:
    """For a run's duration: the Python-level handlers of SIGINT, SIGTERM and SIGHUP go
    through :data:`SHIELD` (signals left at the operating system's default or ignored are
    left alone). Nested uses keep the outermost installation."""
    if threading.current_thread() is not threading.main_thread() or SHIELD.previous:
        yield
        return
    installed = {}
    try:
        for s in _HELD:
            current = signal.getsignal(s)
            if callable(current):
                installed[s] = current
        SHIELD.previous = installed
        for s in installed:
            signal.signal(s, SHIELD.handler)
        yield
    finally:
        for s, old in installed.items():
            signal.signal(s, old)
        SHIELD.previous = {}
        SHIELD.pending = None
