"""Integration methods. ``get_solver(name)`` looks one up by its YAML name."""

from __future__ import annotations

from rastflow.errors import RastflowError
from rastflow.solvers.base import (
    RK4,
    ExplicitRungeKutta,
    ForwardEuler,
    Solver,
    SolverStats,
    Status,
    StepResult,
)

#: YAML name -> solver class. Later solver modules add themselves here.
SOLVERS: dict[str, type[Solver]] = {
    "euler": ForwardEuler,
    "rk4": RK4,
}


def get_solver(name: str) -> Solver:
    """Instantiate the solver registered as ``name``; unknown names raise with a suggestion."""
    try:
        return SOLVERS[name]()
    except KeyError:
        import difflib

        near = difflib.get_close_matches(name, SOLVERS, n=1)
        hint = f"; did you mean `{near[0]}`?" if near else f"; known: {', '.join(sorted(SOLVERS))}"
        raise RastflowError(f"unknown solver `{name}`{hint}") from None


__all__ = [
    "RK4", "SOLVERS", "ExplicitRungeKutta", "ForwardEuler", "Solver", "SolverStats", "Status",
    "StepResult", "get_solver",
]
