"""Explicit Runge-Kutta methods as tableaus over :meth:`ExplicitRungeKutta.step`.

* :class:`Heun` ("heun"): Heun's second-order method at a fixed step; :class:`HeunEuler`
  ("heun_euler"): the same with forward Euler embedded (error order 1), adaptive.
* :class:`Dopri5` ("dopri5"): Dormand & Prince 5(4), FSAL, with the fourth-order continuous
  extension of Hairer, Norsett & Wanner (Solving ODEs I, 2nd ed., Sec. II.6, and the
  ``dopri5`` code). Local extrapolation: the fifth-order solution is propagated and
  ``b_err = b - b_hat`` estimates the error of the fourth-order one.

Both work fixed-step (``ConstantStep``; the error estimate is then ignored) and adaptive.
"""

from __future__ import annotations

import numpy as np

from rastflow.solvers.base import ExplicitRungeKutta
from rastflow.solvers.dense import DenseOutput


class Heun(ExplicitRungeKutta):
    """Heun's method (explicit trapezoidal rule), order 2, at a fixed step ``dt``."""

    name = "heun"
    order = 2

    def __init__(self):
        super().__init__(
            a=np.array([[0.0, 0.0], [1.0, 0.0]]),
            b=np.array([0.5, 0.5]),
            c=np.array([0.0, 1.0]),
        )


class HeunEuler(ExplicitRungeKutta):
    """Heun's method with forward Euler embedded (error order 1): an adaptive 2(1) pair,
    stepped by the error controller (``rtol``/``atol``), not by ``dt``."""

    name = "heun_euler"
    order = 2
    error_order = 1

    def __init__(self):
        super().__init__(
            a=np.array([[0.0, 0.0], [1.0, 0.0]]),
            b=np.array([0.5, 0.5]),
            c=np.array([0.0, 1.0]),
            # b - b_hat with b_hat = (1, 0), forward Euler.
            b_err=np.array([-0.5, 0.5]),
        )


_DOPRI5_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0, 0.0],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0],
])
_DOPRI5_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
_DOPRI5_B_HAT = np.array([5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200,
                          187 / 2100, 1 / 40])
_DOPRI5_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])

#: Weights of the fifth dense-output coefficient (Hairer's ``d1..d7``; ``d2 = 0``).
DOPRI5_DENSE_D = np.array([
    -12715105075 / 11282082432, 0.0, 87487479700 / 32700410799, -10690763975 / 1880347072,
    701980252875 / 199316789632, -1453857185 / 822651844, 69997945 / 29380423,
])


def dopri5_dense_coefficients(x0: np.ndarray, x1: np.ndarray, k: np.ndarray,
                              h: float) -> np.ndarray:
    """The five (n,) coefficient vectors of the Dopri5 continuous extension.

    ``x0``, ``x1`` (n,) the states at both ends, ``k`` (7, n) the stages (``k[6]`` is
    ``f(t + h, x1)``). Returns ``r`` (5, n) for :func:`dopri5_dense_evaluate`.
    """
    r = np.empty((5, x0.shape[0]))
    r[0] = x0
    r[1] = x1 - x0
    r[2] = h * k[0] - r[1]
    r[3] = r[1] - h * k[6] - r[2]
    r[4] = h * (DOPRI5_DENSE_D @ k)
    return r


def dopri5_dense_evaluate(r: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Evaluate the Dopri5 continuous extension at ``theta`` (m,); returns (m, n).

    ``x(t + theta h) = r0 + theta (r1 + (1-theta) (r2 + theta (r3 + (1-theta) r4)))``, a
    fourth-order interpolant matching both ends and both end derivatives.
    """
    out = np.empty((theta.shape[0], r.shape[1]))
    for m in range(theta.shape[0]):
        s = theta[m]
        s1 = 1.0 - s
        out[m] = r[0] + s * (r[1] + s1 * (r[2] + s * (r[3] + s1 * r[4])))
    return out


class Dopri5(ExplicitRungeKutta):
    """Dormand-Prince 5(4): 7 stages, FSAL (6 new ``f`` calls per step), dense output.

    ``b_err = b - b_hat``; ``order`` 5 (propagated), ``error_order`` 4 (embedded).
    """

    name = "dopri5"
    order = 5
    error_order = 4
    fsal = True

    def __init__(self):
        super().__init__(a=_DOPRI5_A, b=_DOPRI5_B, c=_DOPRI5_C, b_err=_DOPRI5_B - _DOPRI5_B_HAT)

    @property
    def b_hat(self) -> np.ndarray:
        """Weights of the embedded fourth-order solution."""
        return self.b - self.b_err

    def dense_output(self, f, t, x, h, result, stats) -> DenseOutput:
        """Fourth-order continuous extension; no extra ``f`` evaluations."""
        r = dopri5_dense_coefficients(x, result.x, result.stages, h)
        return DenseOutput(t, h, lambda theta: dopri5_dense_evaluate(r, theta))
