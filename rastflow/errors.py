"""The rastflow error hierarchy.

Every error is one sentence naming the object and, where there is one, the fix. Errors that
come from a place in a file carry a :class:`Location`; the CLI prints them as
``file:line:col: error: message`` and never shows a traceback unless asked (``--debug``).

::

    RastflowError
    ├── DiagramError            (file, line, key)
    ├── CompileError
    │   ├── PortError
    │   ├── UnitError
    │   └── AlgebraicLoopError  (lists the cycle)
    ├── BlockError              (block, kernel, t, x, u; raised ``from`` the cause)
    └── SolverError             (t, step, status)
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class Location:
    """Where a value came from: file path, 1-based line and column (0 when unknown)."""

    file: str
    line: int = 0
    col: int = 0

    def __str__(self) -> str:
        if self.line:
            return f"{self.file}:{self.line}:{self.col}"
        return self.file


class RastflowError(Exception):
    """Base of every error rastflow raises on purpose."""

    exit_code = 1

    def __init__(self, message: str, loc: Location | None = None):
        super().__init__(message)
        self.message = message
        self.loc = loc

    def __str__(self) -> str:
        return f"{self.loc}: {self.message}" if self.loc else self.message


class DiagramError(RastflowError):
    """The diagram (or a params, scenario or table file) is invalid."""

    exit_code = 3

    def __init__(self, message: str, loc: Location | None = None, key: str | None = None):
        super().__init__(message, loc)
        self.key = key


class CompileError(DiagramError):
    """The diagram parsed, but its blocks cannot be wired into a model."""


class PortError(CompileError):
    """Unknown, unconnected or doubly driven port."""


class UnitError(CompileError):
    """A quantity has the wrong physical dimension, or two wired ports disagree."""


class InferredUnitError(UnitError):
    """Units inferred along wires disagree (:mod:`rastflow.model.unitflow`): a check a
    diagram written for an older rastflow may fail; a replay goes on without it."""


class AlgebraicLoopError(CompileError):
    """A cycle of direct-feedthrough connections; ``cycle`` lists ``block.port`` names."""

    def __init__(self, message: str, loc: Location | None = None, cycle: tuple[str, ...] = ()):
        super().__init__(message, loc)
        self.cycle = cycle


class BlockError(RastflowError):
    """A block kernel raised; carries the block path, kernel name, time, state and inputs."""

    def __init__(self, message: str, block: str = "", kernel: str = "", t: float = float("nan"),
                 x=None, u=None):
        super().__init__(message)
        self.block = block
        self.kernel = kernel
        self.t = t
        self.x = x
        self.u = u


class SolverError(RastflowError):
    """The integration could not continue (step too small, non-finite state, ...)."""

    def __init__(self, message: str, t: float = float("nan"), step: int = -1, status=None):
        super().__init__(message)
        self.t = t
        self.step = step
        self.status = status


class RegistryError(RastflowError):
    """A block class is malformed (declared ports, states and kernels disagree)."""


class Interrupted(KeyboardInterrupt):
    """A run stopped by a termination signal (SIGTERM, SIGHUP) as by Ctrl-C: the run's file
    is finished with status ``interrupted`` naming the signal, the exit code is 128 + its
    number."""

    def __init__(self, signum: int):
        import signal

        super().__init__(signum)
        self.signum = int(signum)
        try:
            self.signal_name = signal.Signals(self.signum).name
        except ValueError:
            self.signal_name = f"signal {self.signum}"



def interrupt_in(exc: BaseException | None) -> KeyboardInterrupt | None:
    """The Ctrl-C (or termination signal) carried by ``exc``, if any.

    A signal that arrives while a compiled (numba) function runs is handled as that function
    returns: CPython then reports ``SystemError: ... returned a result with an exception set``
    with the ``KeyboardInterrupt`` as its cause. Every broad ``except`` around compiled code
    asks this first, so an interrupt is never mistaken for a solver failure or a reason to
    redo the step on the reference path.
    """
    for _ in range(16):  # a bounded walk: a cause chain may be circular
        if exc is None:
            return None
        if isinstance(exc, KeyboardInterrupt):
            return exc
        exc = exc.__cause__ or (None if exc.__suppress_context__ else exc.__context__)
    return None


def reraise_interrupt(exc: BaseException) -> None:
    """Raise the interrupt carried by ``exc`` (see :func:`interrupt_in`); otherwise return."""
    found = interrupt_in(exc)
    if found is not None:
        raise found.with_traceback(None) from None


def closest(name: str, candidates: Iterable[str]) -> str | None:
    """The candidate a "did you mean" names for ``name``: one that differs only in case,
    else difflib's closest (``None``: nothing near)."""
    import difflib

    options = [str(c) for c in candidates]
    folded = [c for c in options if c.lower() == name.lower()]
    if folded:
        return folded[0]
    near = difflib.get_close_matches(name, options, n=1)
    return near[0] if near else None
