"""Tableau identities and order conditions of every tableau-defined method.

Order conditions are checked through rooted trees: a Runge-Kutta method has order p iff
``b . Phi(t) = 1 / gamma(t)`` for every rooted tree t with at most p vertices (Butcher).
Tableau entries are double-precision roundings of rationals or of 17-digit literature values,
so identities hold to a few ulp: tolerance 1e-14 (about 50 ulp of 1).
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from rastflow.solvers import RK4, TRBDF2, Dopri5, Heun, HeunEuler, Ros34PW2
from rastflow.solvers.rk import DOPRI5_DENSE_D

TOL = 1e-14


@cache
def rooted_trees(order: int) -> tuple:
    """All rooted trees with ``order`` vertices, each a sorted tuple of child subtrees."""
    if order == 1:
        return ((),)
    trees = set()
    # A tree of order n: a root with a multiset of subtrees whose orders sum to n - 1.
    for parts in _partitions(order - 1):
        for children in _children(parts):
            trees.add(tuple(sorted(children)))
    return tuple(sorted(trees))


def _partitions(n: int, largest: int | None = None):
    largest = n if largest is None else largest
    if n == 0:
        yield ()
        return
    for k in range(min(n, largest), 0, -1):
        for rest in _partitions(n - k, k):
            yield (k,) + rest


def _children(parts):
    if not parts:
        yield ()
        return
    first, rest = parts[0], parts[1:]
    for tree in rooted_trees(first):
        for others in _children(rest):
            yield (tree,) + others


def tree_order(tree) -> int:
    return 1 + sum(tree_order(c) for c in tree)


def tree_gamma(tree) -> int:
    return tree_order(tree) * math.prod(tree_gamma(c) for c in tree)


def elementary_weight(a: np.ndarray, tree) -> np.ndarray:
    """Stage vector Phi_i(t) = prod over children of (A Phi(child))_i."""
    out = np.ones(a.shape[0])
    for child in tree:
        out = out * (a @ elementary_weight(a, child))
    return out


def max_order_residual(a, b, order: int) -> float:
    worst = 0.0
    for p in range(1, order + 1):
        for tree in rooted_trees(p):
            worst = max(worst, abs(b @ elementary_weight(a, tree) - 1.0 / tree_gamma(tree)))
    return worst


def test_tree_count():
    # Known counts of rooted trees of order 1..5 (OEIS A000081): the enumeration is right.
    assert [len(rooted_trees(p)) for p in range(1, 6)] == [1, 1, 2, 4, 9]


@pytest.mark.parametrize("method", [Heun(), RK4(), Dopri5()], ids=lambda m: m.name)
def test_explicit_tableau_structure(method):
    a, b, c = method.a, method.b, method.c
    assert np.allclose(np.triu(a), 0.0, atol=0.0), "explicit: strictly lower triangular"
    np.testing.assert_allclose(a.sum(axis=1), c, atol=TOL)
    assert abs(b.sum() - 1.0) < TOL
    if method.b_err is not None:
        assert abs(method.b_err.sum()) < TOL, "b - b_hat must sum to 0 (both consistent)"


@pytest.mark.parametrize("method", [Heun(), RK4(), Dopri5()], ids=lambda m: m.name)
def test_explicit_order_conditions(method):
    assert max_order_residual(method.a, method.b, method.order) < TOL
    # ... and not one order more (the declared order is sharp).
    assert max_order_residual(method.a, method.b, method.order + 1) > 1e-6


@pytest.mark.parametrize("method", [HeunEuler(), Dopri5()], ids=lambda m: m.name)
def test_embedded_order_conditions(method):
    b_hat = method.b - method.b_err
    assert max_order_residual(method.a, b_hat, method.error_order) < TOL
    assert max_order_residual(method.a, b_hat, method.error_order + 1) > 1e-6


def test_dopri5_fsal_structure():
    m = Dopri5()
    assert m.fsal
    np.testing.assert_array_equal(m.a[-1], m.b)
    assert m.c[-1] == 1.0 and m.b[-1] == 0.0


def test_dopri5_dense_weights_vanish_at_the_ends():
    # The fifth coefficient multiplies theta^2 (1-theta)^2, so it must not change the
    # interpolant's consistency: its weights sum to zero (a constant f gives no correction).
    assert abs(DOPRI5_DENSE_D.sum()) < TOL


def test_trbdf2_tableau():
    m = TRBDF2()
    np.testing.assert_allclose(m.a.sum(axis=1), m.c, atol=TOL)
    np.testing.assert_allclose(m.a[-1], m.b, atol=0.0)  # stiffly accurate
    diag = np.diag(m.a)
    assert diag[0] == 0.0 and np.allclose(diag[1:], m.gamma, atol=0.0)  # ESDIRK, one LU
    assert abs(m.c[1] - (2.0 - math.sqrt(2.0))) < TOL
    assert max_order_residual(m.a, m.b, 2) < TOL
    assert max_order_residual(m.a, m.b, 3) > 1e-6


class TestRos34PW2Tableau:
    """Rosenbrock conditions (Hairer & Wanner II, Table IV.7.1) with beta = alpha + gamma."""

    m = Ros34PW2()
    alpha, gam, b, b_hat = m.alpha, m.gamma_matrix, m.b, m.b_hat
    g = gam[0, 0]
    beta = alpha + np.tril(gam, -1)
    a_i = alpha.sum(axis=1)
    b_i = beta.sum(axis=1)

    def conditions(self, w):
        return [
            w.sum() - 1.0,
            w @ self.b_i - (0.5 - self.g),
            w @ self.a_i ** 2 - 1.0 / 3.0,
            w @ (self.beta @ self.b_i) - (1.0 / 6.0 - self.g + self.g ** 2),
        ]

    def test_structure(self):
        assert np.allclose(np.diag(self.gam), self.g, atol=0.0)
        assert np.allclose(np.triu(self.alpha), 0.0, atol=0.0)
        # Stiffly accurate: b is the last row of alpha + gamma (so R(inf) = 0).
        np.testing.assert_allclose(self.alpha[-1] + self.gam[-1], self.b, atol=TOL)

    def test_order_3_and_embedded_order_2(self):
        # Literature coefficients are given to 17 digits: residuals ~1e-16.
        assert np.max(np.abs(self.conditions(self.b))) < TOL
        assert np.max(np.abs(self.conditions(self.b_hat)[:2])) < TOL
        assert np.max(np.abs(self.conditions(self.b_hat)[2:])) > 1e-3

    def test_w_method_conditions_of_order_2(self):
        # For a W-method the J-terms separate: sum b_i alpha_i = 1/2 and sum b_i gamma_i = 0
        # (gamma_i = row sums of Gamma incl. diagonal) must hold on their own.
        assert abs(self.b @ self.a_i - 0.5) < TOL
        assert abs(self.b @ self.gam.sum(axis=1)) < TOL

    def test_dense_output_weights_reach_b(self):
        np.testing.assert_allclose(self.m.dense_weights.sum(axis=1), self.b, atol=TOL)
