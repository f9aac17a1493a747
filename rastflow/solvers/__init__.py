"""Integration methods. ``get_solver(name)`` looks one up by its YAML name.

The solver classes load on first use (PEP 562): the implicit methods pull in
``scipy.linalg`` and the scipy wrappers ``scipy.integrate``, half a second of imports an
RK4 run never needs.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from typing import Any

from rastflow.errors import RastflowError

#: public name -> the submodule that defines it
_WHERE = {
    "RK4": "base", "ExplicitRungeKutta": "base", "ForwardEuler": "base", "Solver": "base",
    "SolverStats": "base", "Status": "base", "StepResult": "base",
    "ConstantStep": "control", "PIController": "control",
    "Crossing": "events", "find_event": "events",
    "TRBDF2": "implicit", "BackwardEuler": "implicit", "Ros34PW2": "implicit",
    "AdaptiveIntegrator": "integrator", "make_integrator": "integrator",
    "Dopri5": "rk", "Heun": "rk", "HeunEuler": "rk",
    "ScipyBDF": "scipy_ivp", "ScipyIntegrator": "scipy_ivp", "ScipyLSODA": "scipy_ivp",
    "ScipyRadau": "scipy_ivp", "ScipyRK45": "scipy_ivp",
}

#: YAML name -> the solver class's public name
_SOLVER_NAMES = {
    "euler": "ForwardEuler",
    "rk4": "RK4",
    "heun": "Heun",
    "heun_euler": "HeunEuler",
    "dopri5": "Dopri5",
    "backward_euler": "BackwardEuler",
    "trbdf2": "TRBDF2",
    "ros34pw2": "Ros34PW2",
    "rosenbrock": "Ros34PW2",
    "stiff": "Ros34PW2",
    "lsoda": "ScipyLSODA",
    "bdf": "ScipyBDF",
    "radau": "ScipyRadau",
    "rk45": "ScipyRK45",
}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'rastflow.solvers' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"rastflow.solvers.{module}"), name)
    globals()[name] = value
    return value


class _Solvers(Mapping):
    """YAML name -> solver class, each class imported when it is first looked up."""

    def __getitem__(self, name: str) -> type:
        return __getattr__(_SOLVER_NAMES[name])

    def __iter__(self) -> Iterator[str]:
        return iter(_SOLVER_NAMES)

    def __len__(self) -> int:
        return len(_SOLVER_NAMES)


#: YAML name -> solver class (a read-only mapping; the names need no import)
SOLVERS: Mapping[str, type] = _Solvers()


def get_solver(name: str):
    """Instantiate the solver registered as ``name``; unknown names raise with a suggestion."""
    try:
        return SOLVERS[name]()
    except KeyError:
        import difflib

        near = difflib.get_close_matches(name, SOLVERS, n=1)
        hint = f"; did you mean `{near[0]}`?" if near else f"; known: {', '.join(sorted(SOLVERS))}"
        raise RastflowError(f"unknown solver `{name}`{hint}") from None


__all__ = sorted(_WHERE) + ["SOLVERS", "get_solver"]
