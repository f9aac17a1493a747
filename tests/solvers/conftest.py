"""Shared test problems for the solver tests (analytic or expm references)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

#: A non-normal, oscillatory, non-stiff linear system (eigenvalues -1 +- 2i-ish and -0.5).
A_LIN = np.array([[-1.0, 2.0, 0.0], [-2.0, -1.0, 0.5], [0.0, 0.3, -0.5]])
B_LIN = np.array([0.5, 0.0, 1.0])
OMEGA = 1.5
X0_LIN = np.array([1.0, 0.5, -0.3])


class ForcedLinear:
    """``x' = A x + b sin(omega t)``: exercises the time arguments of every stage.

    Exact solution: the 5-state autonomous system ``(x, sin, cos)`` through ``expm``.
    """

    A = A_LIN
    b = B_LIN
    x0 = X0_LIN

    def __init__(self):
        m = np.zeros((5, 5))
        m[:3, :3] = A_LIN
        m[:3, 3] = B_LIN
        m[3, 4] = OMEGA
        m[4, 3] = -OMEGA
        self._m = m

    def f(self, t, x):
        return self.A @ x + self.b * np.sin(OMEGA * t)

    def jac(self, t, x):
        return self.A.copy()

    def exact(self, t, t0=0.0, x0=None):
        """State at ``t`` starting from ``x0`` (default ``self.x0``) at ``t0``."""
        x0 = self.x0 if x0 is None else x0
        z0 = np.r_[x0, np.sin(OMEGA * t0), np.cos(OMEGA * t0)]
        return (expm(self._m * (t - t0)) @ z0)[:3]


@pytest.fixture
def forced_linear():
    return ForcedLinear()
