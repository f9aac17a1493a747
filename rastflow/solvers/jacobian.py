"""Finite-difference Jacobians grouped by a sparsity pattern (Curtis-Powell-Reid).

Columns that share no nonzero row can be perturbed together: one ``f`` call then gives all
their columns. :func:`color_columns` groups the columns by a greedy colouring of the column
intersection graph (largest column first); a tridiagonal pattern needs 3 calls whatever
``n`` is, a dense one ``n``.

:class:`JacobianSetup` is what an implicit method keeps from ``init``: the groups, the row
indices of each column, the typical state magnitudes and an optional analytic Jacobian.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rastflow.errors import RastflowError

_SQRT_EPS = float(np.sqrt(np.finfo(float).eps))


def color_columns(sparsity: np.ndarray) -> list[np.ndarray]:
    """Group the columns of an (n, n) boolean ``sparsity`` so no group shares a row.

    Greedy colouring, columns in order of decreasing nonzero count. Returns a list of index
    arrays; every column is in exactly one group.
    """
    pattern = np.asarray(sparsity, dtype=bool)
    n_rows, n_cols = pattern.shape
    counts = pattern.sum(axis=0)
    order = np.argsort(-counts, kind="stable")
    used: list[np.ndarray] = []
    members: list[list[int]] = []
    for j in order:
        rows = np.flatnonzero(pattern[:, j])
        for g in range(len(used)):
            if not used[g][rows].any():
                used[g][rows] = True
                members[g].append(int(j))
                break
        else:
            mask = np.zeros(n_rows, dtype=bool)
            mask[rows] = True
            used.append(mask)
            members.append([int(j)])
    return [np.array(sorted(m), dtype=np.intp) for m in members]


@dataclass(frozen=True)
class JacobianSetup:
    """How an implicit method obtains ``df/dx``: analytic ``jac`` or grouped differences."""

    n: int
    groups: tuple[np.ndarray, ...]
    rows: tuple[np.ndarray, ...] | None
    x_typ: np.ndarray
    jac: Callable[[float, np.ndarray], np.ndarray] | None = None

    @classmethod
    def build(cls, n: int, *, sparsity=None, jac=None, x_typ=None) -> JacobianSetup:
        """Validate the pattern and colour it once."""
        typ = np.ones(n) if x_typ is None else np.broadcast_to(
            np.asarray(x_typ, dtype=float), (n,)).copy()
        if sparsity is None:
            groups = tuple(np.array([j], dtype=np.intp) for j in range(n))
            return cls(n=n, groups=groups, rows=None, x_typ=typ, jac=jac)
        pattern = np.asarray(sparsity, dtype=bool)
        if pattern.shape != (n, n):
            raise RastflowError(
                f"Jacobian sparsity pattern has shape {pattern.shape}; it must be ({n}, {n})")
        rows = tuple(np.flatnonzero(pattern[:, j]) for j in range(n))
        return cls(n=n, groups=tuple(color_columns(pattern)), rows=rows, x_typ=typ, jac=jac)

    @property
    def evals_per_jacobian(self) -> int:
        """``f`` calls one finite-difference Jacobian costs (0 when analytic)."""
        return 0 if self.jac is not None else len(self.groups)


def fd_jacobian(f, t: float, x: np.ndarray, f0: np.ndarray, setup: JacobianSetup,
                stats) -> np.ndarray:
    """Forward-difference Jacobian (n, n) at ``(t, x)`` with ``f0 = f(t, x)`` given.

    Increment ``delta_j = sqrt(eps) * max(|x_j|, x_typ_j)`` (made exactly representable);
    one ``f`` call per column group, counted in ``stats.rhs_evals``.
    """
    n = x.shape[0]
    jac = np.zeros((n, n))
    delta = _SQRT_EPS * np.maximum(np.abs(x), setup.x_typ)
    delta = (x + delta) - x
    for group in setup.groups:
        xp = x.copy()
        xp[group] += delta[group]
        df = np.asarray(f(t, xp), dtype=float) - f0
        stats.rhs_evals += 1
        if setup.rows is None:
            for j in group:
                jac[:, j] = df / delta[j]
        else:
            for j in group:
                r = setup.rows[j]
                jac[r, j] = df[r] / delta[j]
    return jac


def evaluate_jacobian(f, t: float, x: np.ndarray, f0: np.ndarray, setup: JacobianSetup,
                      stats) -> np.ndarray:
    """``df/dx`` at ``(t, x)``: the analytic one if given, else :func:`fd_jacobian`.

    Counts one ``stats.jac_evals``.
    """
    stats.jac_evals += 1
    if setup.jac is not None:
        jac = np.array(setup.jac(t, x), dtype=float)
        if jac.shape != (setup.n, setup.n):
            raise RastflowError(
                f"Jacobian function returned shape {jac.shape}; it must be ({setup.n}, {setup.n})")
        return jac
    return fd_jacobian(f, t, x, f0, setup, stats)


def fd_time_derivative(f, t: float, x: np.ndarray, f0: np.ndarray, h: float, stats) -> np.ndarray:
    """Forward difference ``df/dt`` at ``(t, x)``, increment ``sqrt(eps) * max(|t|, h)``."""
    dt = _SQRT_EPS * max(abs(t), abs(h), 1e-300)
    dt = (t + dt) - t
    stats.rhs_evals += 1
    return (np.asarray(f(t + dt, x), dtype=float) - f0) / dt
