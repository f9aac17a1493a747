"""Model analysis: the Jacobian at the initial point and what it says about stiffness.

``stiffness_report`` estimates the eigenvalues of d(dx/dt)/dx at t0 by finite differences
(grouped by the wiring's sparsity), reports their spread, names the states that dominate the
fastest modes, and suggests a solver and step. Linearization for trim studies will build on
the same Jacobian.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rastflow.model.compiled import CompiledModel

#: |lambda| * h limits of explicit methods on the negative real axis
RK4_REAL_LIMIT = 2.785
EULER_REAL_LIMIT = 2.0


def jacobian(model: CompiledModel, t: float = 0.0, x: np.ndarray | None = None,
             seed: int = 0) -> np.ndarray:
    """Central-difference Jacobian of the right-hand side at ``(t, x)`` (default: t0, x0),
    with the discrete blocks' outputs held at their initial values."""
    from rastflow.engine.evaluator import Evaluator

    ev = Evaluator(model, seed)
    x = np.array(model.x0 if x is None else x, dtype=float)
    ev.major_outputs(t, x, frozenset(i for r in model.rates for i in r.blocks))
    n = x.shape[0]
    jac = np.zeros((n, n))
    scale = np.array([s.atol if s.atol else 0.0 for s in model.states
                      for _ in range(int(np.prod(s.shape)) if s.shape else 1)])
    for j in range(n):
        h = 1e-6 * max(abs(x[j]), scale[j] * 1e3, 1e-6)
        xp = x.copy()
        xm = x.copy()
        xp[j] += h
        xm[j] -= h
        jac[:, j] = (ev.rhs(t, xp) - ev.rhs(t, xm)) / (2.0 * h)
    return jac


def stiffness_report(model: CompiledModel) -> dict[str, Any]:
    """Eigenvalue spread at t0, the fastest states and a solver suggestion (a t0 figure,
    and the suggestion says so: the model's start is not sampled)."""
    if model.n_states == 0:
        return {"n_states": 0, "suggestion": "no continuous states: any solver"}
    jac = jacobian(model)
    if not np.all(np.isfinite(jac)):
        return {"n_states": model.n_states, "suggestion": "the Jacobian at t0 is not finite"}
    eig, vec = np.linalg.eig(jac)
    mags = np.abs(eig)
    fastest = int(np.argmax(mags))
    nonzero = mags[mags > 1e-9 * max(mags.max(), 1e-300)]
    lam_max = float(mags.max())
    lam_min = float(nonzero.min()) if nonzero.size else 0.0
    spread = lam_max / lam_min if lam_min > 0 else math.inf
    weights = np.abs(vec[:, fastest])
    order = np.argsort(-weights)
    from rastflow.analysis.equivalent import state_names

    entry = state_names(model)[:model.n_states]       # one per element of x
    names = [entry[i] for i in order[:3] if weights[i] > 0.1 * weights.max()]
    dt_rk4 = RK4_REAL_LIMIT / lam_max if lam_max > 0 else math.inf
    stiff = spread > 1e3 and lam_max > 1e3
    if lam_max == 0.0:
        suggestion = ("no dynamics at t0 (every eigenvalue 0: the states are driven by "
                      "their inputs alone): any solver; its step is set by the inputs")
    elif stiff:
        suggestion = (f"stiff (eigenvalue spread {spread:.3g}): use `rosenbrock` (or the "
                      f"reference solvers `radau`/`bdf`); explicit RK4 would need dt < "
                      f"{dt_rk4:.3g} s")
    else:
        suggestion = (f"not stiff at t0: `dopri5`, or `rk4` with dt below {dt_rk4:.3g} s "
                      f"(stability limit; accuracy may ask for less). A t0 figure only: a "
                      f"model that stiffens as it runs (a species still at 0, a valve "
                      f"still shut) is not seen here; if dopri5 takes many steps, use "
                      f"`rosenbrock`")
    return {
        "n_states": model.n_states,
        "lambda_max": lam_max,
        "lambda_min": lam_min,
        "spread": spread,
        "fastest_eigenvalue": [float(eig[fastest].real), float(eig[fastest].imag)],
        "fastest_states": names,
        "rk4_dt_limit": dt_rk4,
        "stiff": bool(stiff),
        "suggestion": suggestion,
    }
