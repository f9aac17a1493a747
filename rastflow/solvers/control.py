"""Step-size controllers: separate objects from the solvers (swap one to go adaptive).

* :class:`ConstantStep` - fixed ``dt``; the error estimate, if any, is ignored.
* :class:`PIController` - Gustafsson's PI control of the weighted RMS error norm, Hairer's
  initial-step selection.

Controllers are immutable configuration; the per-run memory (the previous error norm,
whether the last attempt was rejected) is a :class:`ControllerState` the driver threads
through :meth:`PIController.adapt`.

The error exponent is ``1/k`` with ``k = error_order + 1``: the embedded estimate of a
method with ``error_order`` q behaves like ``C h^(q+1)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rastflow.errors import RastflowError, SolverError
from rastflow.solvers.base import Status

_EPS = float(np.finfo(float).eps)


def rms_norm(v: np.ndarray, scale: np.ndarray) -> float:
    """Weighted RMS norm ``sqrt(mean((v / scale)^2))``; 0 for an empty vector."""
    if v.shape[0] == 0:
        return 0.0
    w = v / scale
    return float(np.sqrt(np.dot(w, w) / v.shape[0]))


@dataclass(frozen=True)
class ControllerState:
    """What a controller remembers between steps."""

    err_prev: float = 1.0
    rejected: bool = False


@dataclass(frozen=True)
class ConstantStep:
    """Fixed step ``dt`` [s].

    ``state_scale`` (scalar or per-state vector) is the typical magnitude of each state; it
    sets finite-difference increments and Newton tolerances of implicit methods, which have
    no tolerances of their own in fixed-step use. Default 1 in every state's unit.
    """

    dt: float
    state_scale: float | np.ndarray = 1.0

    adaptive = False

    def __post_init__(self):
        if not (math.isfinite(self.dt) and self.dt > 0.0):
            raise RastflowError(f"ConstantStep needs a finite dt > 0, got {self.dt!r}")

    def typical_scale(self, n: int) -> np.ndarray:
        """(n,) typical state magnitudes."""
        return np.broadcast_to(np.asarray(self.state_scale, dtype=float), (n,)).copy()

    def init_state(self) -> ControllerState:
        return ControllerState()


@dataclass(frozen=True)
class PIController:
    """PI step-size control of the weighted RMS error norm.

    Parameters
    ----------
    rtol : float
        Relative tolerance.
    atol : float or array (n,)
        Absolute tolerance, one per state when states differ in scale (a pressure of 1e7 Pa
        next to a displacement of 1e-3 m).
    h_min, h_max : float
        Step bounds [s]; a step that must shrink below ``h_min`` fails with
        ``Status.STEP_TOO_SMALL``.
    safety : float
        Factor applied to every proposed step.
    alpha, beta : float
        PI exponents in units of ``1/k``: ``h_new = h * (safety / err)^(alpha/k) *
        (err_prev / safety)^(beta/k)``. Defaults 0.7, 0.4: Soderlind's PI.3.4 (Gustafsson
        1991; Hairer & Wanner, Solving ODEs II, Sec. IV.2). ``beta = 0`` is the plain I
        controller.
    safety_inside : bool
        True (default): the safety inside the exponents, as above, so a steady error
        settles at ``err = safety``. False: ``h * safety * err^(-alpha/k) *
        err_prev^(beta/k)``, which settles at ``safety^(k / (alpha - beta))``, 0.35 for the
        Rosenbrock-W method (k = 3) and 0.17 for Dormand-Prince (k = 5). The runs use False
        for the implicit methods, whose rejected steps cost a Jacobian's refresh (the RA
        diagram's Rosenbrock run took 20 % more RHS calls and 40 % more Jacobians with
        True, its rejections 292 -> 1274), and True for the explicit ones (the winch servo
        with Dormand-Prince at rtol 1e-6: 11,909 steps with False, 8,294 with True, 74 of
        them rejected; scipy's RK45 takes 9,089).
    factor_min, factor_max : float
        Bounds of ``h_new / h``. After a rejection the next accepted step does not grow.
    h0 : float or None
        First step [s]; None selects it with Hairer's algorithm (:func:`initial_step`).
    hold : (float, float) or None
        If the proposed factor of an accepted step lies in ``[hold[0], hold[1]]`` the step
        size is kept, so an implicit method can reuse its LU factors (Radau5 uses
        ``(1.0, 1.2)``). Default None: no band. With PI control a band costs steps: at a
        steady error norm ``e`` the PI factor is ``(safety / e)^((alpha-beta)/k)``, only
        slightly above 1, so a band can freeze ``h`` well below what the tolerance allows;
        worth it only where an LU costs more than a few ``f`` calls.
    """

    rtol: float = 1e-6
    atol: float | np.ndarray = 1e-9
    h_min: float = 0.0
    h_max: float = math.inf
    safety: float = 0.9
    alpha: float = 0.7
    beta: float = 0.4
    factor_min: float = 0.2
    factor_max: float = 5.0
    safety_inside: bool = True
    h0: float | None = None
    hold: tuple[float, float] | None = field(default=None)

    adaptive = True

    def __post_init__(self):
        atol = np.asarray(self.atol, dtype=float)
        if not (self.rtol >= 0.0 and np.all(atol >= 0.0) and (self.rtol > 0 or np.all(atol > 0))):
            raise RastflowError("PIController needs rtol >= 0 and atol >= 0, not both zero")
        if not (0.0 <= self.h_min < self.h_max):
            raise RastflowError("PIController needs 0 <= h_min < h_max")
        if not (0.0 < self.factor_min < 1.0 < self.factor_max):
            raise RastflowError("PIController needs factor_min < 1 < factor_max")

    # -- norms ------------------------------------------------------------------------------
    def scale(self, x_old: np.ndarray, x_new: np.ndarray) -> np.ndarray:
        """Per-state error scale ``atol + rtol * max(|x_old|, |x_new|)``."""
        return self.atol + self.rtol * np.maximum(np.abs(x_old), np.abs(x_new))

    def error_norm(self, err: np.ndarray, x_old: np.ndarray, x_new: np.ndarray) -> float:
        """Weighted RMS norm of the error estimate; <= 1 means the step is accepted."""
        return rms_norm(err, self.scale(x_old, x_new))

    def typical_scale(self, n: int) -> np.ndarray:
        """(n,) magnitude below which ``atol`` dominates: ``atol / rtol``."""
        atol = np.broadcast_to(np.asarray(self.atol, dtype=float), (n,))
        if self.rtol > 0.0:
            typ = atol / self.rtol
        else:
            typ = atol * 1e6
        return np.where(typ > 0.0, typ, 1.0)

    def init_state(self) -> ControllerState:
        return ControllerState()

    # -- adaptation -------------------------------------------------------------------------
    def adapt(self, h: float, err_norm: float, state: ControllerState,
              error_order: int) -> tuple[bool, float, ControllerState]:
        """Decide on the attempted step of size ``h`` with error norm ``err_norm``.

        Returns ``(accepted, h_next, new_state)``; ``h_next`` is clipped to ``h_max`` (the
        driver checks ``h_min``).
        """
        k = error_order + 1
        if err_norm <= 1.0:
            if err_norm == 0.0:
                factor = self.factor_max
            else:
                if self.safety_inside:
                    factor = ((self.safety / err_norm) ** (self.alpha / k)
                              * (state.err_prev / self.safety) ** (self.beta / k))
                else:
                    factor = (self.safety * err_norm ** (-self.alpha / k)
                              * state.err_prev ** (self.beta / k))
                factor = min(self.factor_max, max(self.factor_min, factor))
            if state.rejected:
                factor = min(factor, 1.0)
            if self.hold is not None and self.hold[0] <= factor <= self.hold[1]:
                factor = 1.0
            new_state = ControllerState(err_prev=max(err_norm, 1e-4), rejected=False)
            return True, min(h * factor, self.h_max), new_state
        factor = max(self.factor_min, self.safety * err_norm ** (-1.0 / k))
        return False, h * factor, ControllerState(err_prev=state.err_prev, rejected=True)

    def initial_step(self, f, t0: float, x0: np.ndarray, f0: np.ndarray, error_order: int,
                     stats) -> float:
        """First step size: ``h0`` if given, else Hairer's algorithm (one extra ``f`` call)."""
        if self.h0 is not None:
            return min(float(self.h0), self.h_max)
        return initial_step(f, t0, x0, f0, error_order + 1, self.atol, self.rtol, stats,
                            h_max=self.h_max)


def initial_step(f, t0: float, x0: np.ndarray, f0: np.ndarray, k: int, atol, rtol: float,
                 stats, h_max: float = math.inf) -> float:
    """Hairer's starting step (Solving ODEs I, Sec. II.4; the ``hinit`` of ``dopri5``).

    With ``sc = atol + rtol |x0|`` and RMS norms: ``d0 = ||x0||``, ``d1 = ||f0||``;
    ``h0 = 0.01 d0 / d1`` (1e-6 if either is below 1e-5); one Euler step gives
    ``d2 = ||f(t0 + h0, x0 + h0 f0) - f0|| / h0``; ``h1 = (0.01 / max(d1, d2))^(1/k)``
    (``max(1e-6, 1e-3 h0)`` if that max is below 1e-15); result ``min(100 h0, h1, h_max)``.
    """
    sc = atol + rtol * np.abs(x0)
    d0 = rms_norm(x0, sc)
    d1 = rms_norm(f0, sc)
    if not math.isfinite(d0 + d1):
        raise SolverError(f"f({t0:.9g}, x0) overflows the error scale (atol + rtol |x0|); "
                          "check the parameters and tolerances", t=t0, step=0,
                          status=Status.NONFINITE)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, h_max)
    f1 = f(t0 + h0, x0 + h0 * f0)
    stats.rhs_evals += 1
    d2 = rms_norm(np.asarray(f1, dtype=float) - f0, sc) / h0
    dmax = max(d1, d2)
    if not math.isfinite(dmax):
        return h0 * 1e-3
    h1 = max(1e-6, h0 * 1e-3) if dmax <= 1e-15 else (0.01 / dmax) ** (1.0 / k)
    return min(100.0 * h0, h1, h_max)
