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
from rastflow.solvers.control import ConstantStep, PIController
from rastflow.solvers.events import Crossing, find_event
from rastflow.solvers.implicit import TRBDF2, BackwardEuler, Ros34PW2
from rastflow.solvers.integrator import AdaptiveIntegrator, make_integrator
from rastflow.solvers.rk import Dopri5, Heun
from rastflow.solvers.scipy_ivp import (
    ScipyBDF,
    ScipyIntegrator,
    ScipyLSODA,
    ScipyRadau,
    ScipyRK45,
)

#: YAML name -> solver class. Later solver modules add themselves here.
SOLVERS: dict[str, type[Solver]] = {
    "euler": ForwardEuler,
    "rk4": RK4,
    "heun": Heun,
    "dopri5": Dopri5,
    "backward_euler": BackwardEuler,
    "trbdf2": TRBDF2,
    "ros34pw2": Ros34PW2,
    "rosenbrock": Ros34PW2,
    "stiff": Ros34PW2,
    "lsoda": ScipyLSODA,
    "bdf": ScipyBDF,
    "radau": ScipyRadau,
    "rk45": ScipyRK45,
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
    "TRBDF2", "AdaptiveIntegrator", "BackwardEuler", "ConstantStep", "Crossing", "Dopri5",
    "Heun", "PIController", "Ros34PW2", "ScipyBDF", "ScipyIntegrator", "ScipyLSODA",
    "ScipyRK45", "ScipyRadau", "find_event", "make_integrator",
]
