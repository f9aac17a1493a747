"""Dense output: the continuous extension of one accepted step.

A :class:`DenseOutput` maps an absolute time ``tq`` inside the step ``[t, t + h]`` to the
state there. Solvers build one from the data of their step (stage derivatives) through an
``evaluate(theta)`` kernel over the normalised time ``theta = (tq - t) / h``: a plain
function of float arrays, so it can later be compiled with numba unchanged.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


class DenseOutput:
    """State ``x(tq)`` inside one step ``[t, t + h]``.

    ``evaluate(theta)`` takes ``theta`` of shape (m,) and returns (m, n). Calling the object
    with a scalar time returns (n,), with a 1-D array of times (m, n). Evaluation a little
    outside the step extrapolates; the driver decides what range it allows.
    """

    __slots__ = ("t", "h", "_evaluate")

    def __init__(self, t: float, h: float, evaluate: Callable[[np.ndarray], np.ndarray]):
        self.t = float(t)
        self.h = float(h)
        self._evaluate = evaluate

    def __call__(self, tq) -> np.ndarray:
        tq_arr = np.asarray(tq, dtype=float)
        if self.h == 0.0:
            theta = np.zeros(max(tq_arr.size, 1))
        else:
            theta = (np.atleast_1d(tq_arr) - self.t) / self.h
        out = self._evaluate(theta)
        return out[0] if tq_arr.ndim == 0 else out


def hermite_cubic(theta: np.ndarray, h: float, x0: np.ndarray, x1: np.ndarray, f0: np.ndarray,
                  f1: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolant through ``(x0, f0)`` at ``theta = 0``, ``(x1, f1)`` at 1.

    Shapes: ``theta`` (m,), vectors (n,); returns (m, n). Interpolation error O(h^4) when
    the end values and derivatives are exact.
    """
    th = theta[:, None]
    th1 = th - 1.0
    h00 = (1.0 + 2.0 * th) * th1 * th1
    h10 = th * th1 * th1
    h01 = th * th * (3.0 - 2.0 * th)
    h11 = th * th * th1
    return h00 * x0 + (h * h10) * f0 + h01 * x1 + (h * h11) * f1


def hermite_dense(f, t: float, h: float, x0: np.ndarray, x1: np.ndarray,
                  f0: np.ndarray | None, f1: np.ndarray | None, stats) -> DenseOutput:
    """Cubic Hermite dense output; a missing end derivative is evaluated on first use.

    Lazy evaluations call ``f`` (counted in ``stats.rhs_evals``), so the interpolant must be
    used while ``f`` is still the right-hand side the step integrated.
    """
    ends: list[np.ndarray | None] = [
        None if f0 is None else np.array(f0, dtype=float),
        None if f1 is None else np.array(f1, dtype=float),
    ]

    def evaluate(theta: np.ndarray) -> np.ndarray:
        if ends[0] is None:
            ends[0] = np.array(f(t, x0), dtype=float)
            stats.rhs_evals += 1
        if ends[1] is None:
            ends[1] = np.array(f(t + h, x1), dtype=float)
            stats.rhs_evals += 1
        return hermite_cubic(theta, h, x0, x1, ends[0], ends[1])

    return DenseOutput(t, h, evaluate)


def polynomial_dense(t: float, h: float, x0: np.ndarray, coeffs: np.ndarray) -> DenseOutput:
    """Dense output ``x0 + sum_p theta^(p+1) coeffs[p]``; ``coeffs`` (q, n), already times h.

    Used by methods whose continuous extension is a polynomial in ``theta`` with
    stage-combination coefficients (Rosenbrock).
    """

    def evaluate(theta: np.ndarray) -> np.ndarray:
        out = np.empty((theta.shape[0], x0.shape[0]))
        for m in range(theta.shape[0]):
            # Horner in theta: x0 + theta*(c0 + theta*(c1 + ...)).
            acc = coeffs[-1].copy()
            for p in range(coeffs.shape[0] - 2, -1, -1):
                acc = coeffs[p] + theta[m] * acc
            out[m] = x0 + theta[m] * acc
        return out

    return DenseOutput(t, h, evaluate)
