"""Solver interface.

A solver knows only ``f(t, x) -> dx/dt`` over float64 vectors; it knows nothing about blocks,
diagrams or sample times. Multirate timing belongs to the engine, which calls the solver
between sample hits and never asks it to step across one.

Rules an implementer keeps (the engine relies on them):

* ``step`` is a pure function of its arguments: it never mutates ``x`` or the cache it is
  given, and returns a new :class:`StepResult`.
* ``f`` is called with a fresh array or a read-only view; the solver may not keep references
  to arrays ``f`` returns beyond the step (the engine may reuse buffers).
* ``order`` is the global order of the propagated solution; ``error_order`` is the order of
  the embedded error estimate (``None`` for fixed-step-only methods).
* Fixed-step use: the engine computes every ``t`` from integer ticks and passes ``h``; the
  solver does not accumulate time.
* ``init`` builds the first cache (it may be skipped: ``step`` accepts ``cache=None``);
  ``rejected`` gives the cache to retry from after a rejected attempt (same ``t`` and ``x``),
  ``accepted`` the cache to continue from after an accepted one (default ``result.cache``);
  ``dense_output`` builds the continuous extension of an accepted step and may call ``f``
  only while ``f`` is still the one the step used (before the engine changes held inputs).
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from rastflow.solvers.dense import DenseOutput, hermite_dense

RHS = Callable[[float, np.ndarray], np.ndarray]


class Status(enum.Enum):
    """Outcome of a step, carrying its own message."""

    SUCCESS = "step succeeded"
    STEP_TOO_SMALL = "step size fell below the minimum step"
    NONFINITE = "the state or its derivative became non-finite (NaN or inf)"
    NEWTON_FAILED = "the Newton iteration of the implicit method did not converge"
    MAX_STEPS = "the maximum number of steps was reached"

    @property
    def message(self) -> str:
        return self.value


@dataclass
class SolverStats:
    """Counters a run reports (and logs on the ``/_solver`` channel)."""

    steps: int = 0
    rejected: int = 0
    rhs_evals: int = 0
    jac_evals: int = 0
    lu_decomps: int = 0
    events: int = 0
    #: sub-steps a fixed-step implicit method took where the Newton iteration of a whole
    #: step failed with a fresh Jacobian (each step so recovered still ends on the grid;
    #: the sub-steps of a halving that failed part-way count too: they were computed)
    newton_substeps: int = 0

    def as_dict(self) -> dict[str, int]:
        return {k: int(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class StepResult:
    """One attempted step from ``t`` to ``t + h``.

    ``x`` is the proposed new state, ``error`` the embedded error estimate vector (or None),
    ``cache`` whatever the solver wants back on the next call (FSAL derivative, Jacobian,
    LU factors), ``stages`` the stage derivatives kept for dense output.
    """

    x: np.ndarray
    error: np.ndarray | None = None
    cache: Any = None
    status: Status = Status.SUCCESS
    stages: Any = None


class Solver:
    """Base class of every integration method.

    Subclasses set ``name``, ``order``, ``error_order`` and implement :meth:`step`.
    """

    name: ClassVar[str] = ""
    order: ClassVar[int] = 0
    error_order: ClassVar[int | None] = None
    implicit: ClassVar[bool] = False

    @property
    def adaptive(self) -> bool:
        return self.error_order is not None

    def init(self, f: RHS, t: float, x: np.ndarray, stats: SolverStats, *,
             f0: np.ndarray | None = None, jac: Callable | None = None,
             sparsity: np.ndarray | None = None, x_typ: np.ndarray | None = None,
             adaptive: bool = False) -> Any:
        """Return the cache for the first step from ``(t, x)``.

        ``f0`` is ``f(t, x)`` when the caller already has it (initial-step selection);
        ``jac(t, x) -> (n, n)`` a Jacobian of ``f``, ``sparsity`` an (n, n) boolean pattern of
        it, ``x_typ`` (n,) typical state magnitudes (finite-difference increments, Newton
        tolerances), ``adaptive`` whether an error controller drives the steps. Explicit
        methods ignore what they do not use. The default keeps nothing.
        """
        return None

    def rejected(self, cache: Any, result: StepResult) -> Any:
        """Cache to retry from after the step that returned ``result`` was rejected.

        ``cache`` is the one the rejected attempt started from (same ``t`` and ``x``); an
        implicit method may keep the Jacobian it computed during the attempt.
        """
        return cache

    def accepted(self, f: RHS, t: float, x: np.ndarray, h: float, result: StepResult,
                 err_norm: float | None, stats: SolverStats) -> Any:
        """Cache for the next step after the step ``t -> t + h`` from ``x`` was accepted.

        ``err_norm`` is the controller's weighted error norm of the step (None in fixed-step
        use). Implicit methods decide here whether their Jacobian still works. The default
        is ``result.cache``.
        """
        return result.cache

    def dense_output(self, f: RHS, t: float, x: np.ndarray, h: float, result: StepResult,
                     stats: SolverStats) -> DenseOutput:
        """Continuous extension of the accepted step ``t -> t + h`` (``x -> result.x``).

        Default: cubic Hermite through both ends; derivatives it lacks are evaluated on first
        use and counted in ``stats``.
        """
        return hermite_dense(f, t, h, x, result.x, None, None, stats)

    def step(self, f: RHS, t: float, x: np.ndarray, h: float, cache: Any,
             stats: SolverStats) -> StepResult:  # pragma: no cover - interface
        """Attempt one step of size ``h``; count every ``f`` call in ``stats.rhs_evals``."""
        raise NotImplementedError

    def invalidate(self, cache: Any, *, rhs_changed: bool) -> Any:
        """Return the cache to use after the engine changed something at the current time.

        ``rhs_changed`` means a discrete update or event changed ``f`` itself (held inputs),
        so derivatives cached at this time (FSAL) must be recomputed; Jacobians and step size
        may be kept. The default drops everything.
        """
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


@dataclass(frozen=True, repr=False)
class ExplicitRungeKutta(Solver):
    """An explicit Runge-Kutta method given by its Butcher tableau.

    ``a`` (s x s, strictly lower), ``b`` (s), ``c`` (s); ``b_err`` (s) are the weights of
    ``b - b_hat`` for the embedded error estimate, or None. ``fsal`` (first same as last)
    methods have ``c[-1] == 1`` and ``a[-1] == b``: the last stage is ``f(t + h, x_new)`` and
    is returned as the cache, becoming the next step's first stage.
    """

    fsal: ClassVar[bool] = False

    a: np.ndarray = field(default_factory=lambda: np.zeros((1, 1)))
    b: np.ndarray = field(default_factory=lambda: np.ones(1))
    c: np.ndarray = field(default_factory=lambda: np.zeros(1))
    b_err: np.ndarray | None = None

    def step(self, f: RHS, t: float, x: np.ndarray, h: float, cache: Any,
             stats: SolverStats) -> StepResult:
        """Generic explicit RK step.

        Shapes: ``x`` (n,), stage matrix ``k`` (s, n). ``cache`` may hold ``f(t, x)`` (FSAL).
        """
        s = len(self.b)
        k = np.empty((s, x.shape[0]))
        if cache is not None:
            k[0] = cache
        else:
            k[0] = f(t, x)
            stats.rhs_evals += 1
        a, c = self.a, self.c
        xi = x
        for i in range(1, s):
            xi = x + h * (a[i, :i] @ k[:i])
            k[i] = f(t + c[i] * h, xi)
        stats.rhs_evals += s - 1
        if self.fsal:
            # The last stage was evaluated at the new point: reuse that exact vector so the
            # cached derivative belongs to x_new bit for bit.
            x_new = xi
        else:
            x_new = x + h * (self.b @ k)
        err = h * (self.b_err @ k) if self.b_err is not None else None
        return StepResult(x=x_new, error=err, cache=k[s - 1] if self.fsal else None, stages=k)

    def init(self, f, t, x, stats, *, f0=None, jac=None, sparsity=None, x_typ=None,
             adaptive=False):
        """The cache of an explicit method is ``f(t, x)`` when known (used as stage 1)."""
        return None if f0 is None else np.array(f0, dtype=float)

    def invalidate(self, cache, *, rhs_changed):
        """Keep the cached derivative only if ``f`` did not change."""
        return None if rhs_changed else cache

    def dense_output(self, f, t, x, h, result, stats):
        """Cubic Hermite; the first stage is ``f(t, x)``, the end derivative is lazy."""
        f_start = result.stages[0] if result.stages is not None else None
        return hermite_dense(f, t, h, x, result.x, f_start, None, stats)


def _tableau(rows):
    return np.array(rows, dtype=float)


class ForwardEuler(ExplicitRungeKutta):
    """Forward Euler, order 1."""

    name = "euler"
    order = 1

    def __init__(self):
        super().__init__(a=_tableau([[0.0]]), b=_tableau([1.0]), c=_tableau([0.0]))

    def step(self, f, t, x, h, cache, stats):
        stats.rhs_evals += 1
        return StepResult(x=x + h * f(t, x))


class RK4(ExplicitRungeKutta):
    """The classical fourth-order Runge-Kutta method."""

    name = "rk4"
    order = 4

    def __init__(self):
        super().__init__(
            a=_tableau([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1, 0]]),
            b=_tableau([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
            c=_tableau([0, 0.5, 0.5, 1]),
        )

    def step(self, f, t, x, h, cache, stats):
        # Unrolled form of the tableau (same arithmetic order as the generic step up to
        # summation order); the tableau is kept for tests and documentation.
        k1 = f(t, x)
        k2 = f(t + 0.5 * h, x + (0.5 * h) * k1)
        k3 = f(t + 0.5 * h, x + (0.5 * h) * k2)
        k4 = f(t + h, x + h * k3)
        stats.rhs_evals += 4
        return StepResult(x=x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4),
                          stages=np.stack((k1, k2, k3, k4)))
