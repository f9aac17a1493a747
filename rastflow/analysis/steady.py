"""Operating points: the states at which a model is at rest.

:func:`steady_state` solves ``dz/dt = F(t0, z) = 0`` for ``z = [x, xd]``, the continuous
states and the discrete ones, with every input held at its value at ``t0``: the model's
continuous equivalent (:mod:`rastflow.analysis.equivalent`), in which a discrete block's
state moves at ``(update - xd) / T``, so its rest is the update's fixed point and the
discrete outputs follow their inputs. States that have no equilibrium, such as the position
integral of a moving input, are *pinned* by name and keep their initial value.

From a far guess the solve first walks the model's dynamics towards rest (pseudo-transient
continuation: linearly implicit Euler steps that grow as the residual falls), downhill in the
residual, which also reaches an unstable rest; if Newton stalls after that walk, a second one
follows the settling through transients where the residual rises (a loop whose command
builds up over seconds, as in the legacy drive), which only a stable rest attracts. Each
walk ends as soon as its point passes the acceptance test below (the settling walk also
where it wanders, its step long past any transient), and each is followed by a few plain
Newton steps. Only when neither gets there does MINPACK take over
(``scipy.optimize.root``: ``hybr`` from each walk's end, then Levenberg-Marquardt if that
stalls near rest). Everything works in scaled variables: each state is divided by
its scale (its ``atol`` x 1e3, or its magnitude, at least 1e-6), each derivative by the same
scale per second. The point is accepted when one more Newton step would move no state by more than
``tol`` (1e-9) of its scale: the distance to the exact equilibrium, whatever the unit and
however stiff the state (a pressure's derivative is E/V times a flow); or, where a few ulps
of the states alone move a Newton step further (an ill-conditioned Jacobian: the RA
model's is near 1e11), within 4 times that rounding floor and 10 times ``tol``
(``SteadyState.floor`` gives it). The Jacobian is central differences grouped by the
model's sparsity (the wiring), one evaluation per group of independent columns. A point
that does not converge is an error naming the states whose derivative does not settle, by
name, with their residuals.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rastflow.analysis.equivalent import Equivalent, state_names, with_z
from rastflow.errors import RastflowError
from rastflow.model.compiled import CompiledModel

#: how close a steady state must be to the exact equilibrium, in state scales
DEFAULT_TOL = 1e-9
#: a point short of the tolerance is still accepted when it is within this many times the
#: distance rounding alone causes there (the floating-point floor: the RA model's Jacobian
#: has a condition number near 1e11, so a few ulps of its states move a Newton step by far
#: more than 1e-9 of a scale), and within FLOOR_CAP x the tolerance
FLOOR_FACTOR = 4.0
FLOOR_CAP = 10.0
#: the pseudo-transient walk's step grows by at least this factor per accepted step
#: (chosen: 400 steps then span 1e-4 s to the 1e12 s cap, so a loop settling over seconds
#: is walked through, as in the legacy drive's regulator)
MIN_GROWTH = 1.1
#: plain Newton steps tried before MINPACK (chosen: a point the walk left near rest converges
#: quadratically in 3-5; more only delay the fallback)
NEWTON_STEPS = 8
#: a walk step that multiplies the residual by more than this is refused (a blow-up, not a
#: transient)
GROWTH_BOUND = 1e6
#: accepted steps of a walk between two tests of whether it is at rest, once it is near
#: (each test costs about one step: a Jacobian and a least-squares solve)
ASK_EVERY = 8
#: the settling walk gives up once its step exceeds STALL_DT and STALL_STEPS accepted steps
#: in a row there bring no twofold fall of the residual (against where the step passed
#: STALL_DT, then where it last fell twofold; chosen: 1e3 s is beyond
#: the time constants of every shipped diagram, so the walk no longer follows a transient;
#: the Kalman model's, from the diagram's initial state, wandered there for 350 steps, its
#: residual between 6e2 and 2e10, before MINPACK found the rest from the downhill walk's
#: end. 50 steps grow the step 117-fold at MIN_GROWTH, room for a slow mode that still
#: settles to halve the residual; a rise before STALL_DT, a transient, does not count)
STALL_DT = 1e3
STALL_STEPS = 50


class SteadyStateError(RastflowError):
    """No equilibrium found: which states do not settle, and how far they are off."""


@dataclass(frozen=True)
class SteadyState:
    """An operating point: the state vector ``z = [x, xd]`` (continuous ``x``, discrete
    ``xd``), the distance it reaches, the states solved and pinned, and ``model`` starting
    from it (``x0`` and ``xd0`` replaced)."""

    z: np.ndarray
    residual: float
    solved: tuple[str, ...]
    pinned: tuple[str, ...]
    evaluations: int
    model: CompiledModel = dataclasses.field(repr=False)
    t0: float = 0.0
    #: the distance rounding alone causes at ``z`` (measured only when ``residual`` is
    #: above the tolerance; 0 otherwise)
    floor: float = 0.0

    @property
    def x(self) -> np.ndarray:
        """The continuous states."""
        return self.z[:self.model.n_states]

    @property
    def xd(self) -> np.ndarray:
        """The discrete states."""
        return self.z[self.model.n_states:]

    def __getitem__(self, name: str) -> float | np.ndarray:
        """A state's value at the operating point, by name (``"mass.x"``)."""
        names = state_names(self.model)
        hits = [i for i, n in enumerate(names) if n == name or n.startswith(name + "[")]
        if not hits:
            raise KeyError(f"no state `{name}`")
        part = self.z[hits]
        return float(part[0]) if names[hits[0]] == name else part


def _pinned_mask(model: CompiledModel, pin: Sequence[str]) -> np.ndarray:
    import difflib

    names = state_names(model)
    mask = np.zeros(len(names), dtype=bool)
    for name in pin:
        hits = [i for i, n in enumerate(names) if n == name or n.startswith(name + "[")]
        if not hits:
            near = difflib.get_close_matches(name, names, n=1)
            hint = (f"; did you mean `{near[0]}`?" if near else
                    f"; the states are {', '.join(f'`{n}`' for n in names[:12])}"
                    + (f" and {len(names) - 12} more" if len(names) > 12 else ""))
            raise SteadyStateError(f"cannot pin `{name}`: no such state{hint}")
        mask[hits] = True
    return mask



def _pseudo_transient(residual, jac, z: np.ndarray, max_steps: int = 400,
                      settle: bool = False, at_rest=None) -> np.ndarray:
    """Linearly implicit Euler steps of dz/dt = r(z) with a step that grows as the residual
    falls (switched evolution relaxation): from a poor guess this follows the model's own
    settling, stiff parts included, and ends near the rest a Newton solve then polishes.
    A step that does not lower the residual is refused and the next one quartered; with
    ``settle`` a step is refused only when it is not finite or multiplies the residual by
    more than GROWTH_BOUND, and the step grows by MIN_GROWTH at least, so the walk goes on
    through transients where the residual rises. ``at_rest(z)``, the solve's own test of
    a point, ends the walk where it holds: the residual of a stiff model stops falling at
    its rounding floor, far above the walk's 1e-12 (the RA diagram's settling walk spent
    half its steps there). It is asked once the residual has fallen a million-fold, then
    each time it falls a thousandfold more or ASK_EVERY accepted steps later. The settling
    walk also ends where it wanders (see STALL_DT). Returns the last accepted point."""
    r = residual(z)
    if not np.all(np.isfinite(r)):
        return z
    norm = float(np.linalg.norm(r))
    ask_below, asked, since = norm * 1e-6, False, 0
    dt = 1e-4
    eye = np.eye(z.size)
    jz = None           # jac(z), kept while a refused step leaves z where it was
    # the residual where the step first passed STALL_DT or last fell twofold there
    mark, stalled = np.inf, 0
    for _ in range(max_steps):
        if jz is None:
            jz = jac(z)
        try:
            dz = np.linalg.solve(eye / dt - jz, r)
        except np.linalg.LinAlgError:
            dt *= 0.25
            continue
        z_new = z + dz
        r_new = residual(z_new)
        norm_new = float(np.linalg.norm(r_new)) if np.all(np.isfinite(r_new)) else np.inf
        if norm_new < (GROWTH_BOUND * norm if settle else norm):
            # settling, the residual may rise on the way (a filter's rate builds before it
            # decays): the step grows by the residual's fall, and by MIN_GROWTH regardless
            least = MIN_GROWTH if settle else 1.5
            dt = min(dt * min(10.0, max(least, norm / max(norm_new, 1e-300))), 1e12)
            z, r, norm, jz = z_new, r_new, norm_new, None
            if dt >= 1e12 or norm < 1e-12:
                break
            since += 1
            if at_rest is not None and (norm < ask_below or (asked and since >= ASK_EVERY)):
                if at_rest(z):
                    break
                ask_below, asked, since = norm * 1e-3, True, 0
            if settle and dt > STALL_DT:
                if norm < 0.5 * mark:
                    mark, stalled = norm, 0
                else:
                    stalled += 1
                    if stalled >= STALL_STEPS:
                        break
        else:
            dt *= 0.25
            if dt < 1e-12:
                break
    return z


def steady_state(model: CompiledModel, *, pin: Sequence[str] = (), t0: float = 0.0,
                 x_guess: np.ndarray | None = None, tol: float = DEFAULT_TOL,
                 max_evaluations: int = 20_000) -> SteadyState:
    """The operating point of ``model`` at ``t0``: ``F(t0, z) = 0`` for every state of
    ``z = [x, xd]`` not in ``pin``, from ``x_guess`` (default: the diagram's initial state;
    either ``z`` or the continuous part ``x`` alone).

    Raises :class:`SteadyStateError` when no point reaches ``tol`` (the scaled distance, see
    the module docstring).
    """
    from rastflow.analysis.linear import _scales

    eq = Equivalent(model, t=t0)
    n, n_x = eq.n, model.n_states
    z_start = eq.z0.copy()
    if x_guess is not None:
        guess = np.asarray(x_guess, dtype=float).reshape(-1)
        if guess.size == n:
            z_start = guess.copy()
        elif guess.size == n_x:
            z_start[:n_x] = guess
        else:
            raise SteadyStateError(f"x_guess has {guess.size} entries; the model has {n_x} "
                                   f"continuous and {n - n_x} discrete states")
    fixed = _pinned_mask(model, pin)
    free = np.flatnonzero(~fixed)
    names = state_names(model)
    if n == 0 or free.size == 0:
        return SteadyState(z_start, 0.0, (), tuple(names[i] for i in np.flatnonzero(fixed)),
                           0, _started(model, z_start), t0)
    count = [0]
    scale = _scales(model, z_start)
    best_err, w_best, full, floor = _solve(eq, model, free, z_start, scale, count,
                                           max_evaluations, tol)
    best_z = full(w_best)
    z = best_z
    at_floor = best_err <= FLOOR_CAP * tol and best_err <= FLOOR_FACTOR * floor
    if not (best_err <= tol or at_floor):
        r = eq_residual(eq, best_z, free, scale)
        order = np.argsort(-np.abs(np.nan_to_num(r, nan=np.inf)))
        worst = ", ".join(f"`{names[free[i]]}` ({r[i]:.3g} of scale/s)" for i in order[:4]
                          if not abs(r[i]) <= tol)
        raise SteadyStateError(
            f"no steady state of `{model.name}` at t = {t0:g} s: it stays {best_err:.3g} of "
            f"the state scales away (needs {tol:.0e}; rounding alone {floor:.1g}); the "
            f"states whose derivatives do not "
            f"settle: {worst}. "
            f"A state with no equilibrium (a position under a moving input, an integrator "
            f"of a nonzero signal) can be pinned")
    return SteadyState(z, best_err, tuple(names[i] for i in free),
                       tuple(names[i] for i in np.flatnonzero(fixed)), count[0],
                       _started(model, z), t0, floor)


def eq_residual(eq: Equivalent, z: np.ndarray, free: np.ndarray, scale: np.ndarray
                ) -> np.ndarray:
    """The scaled derivatives of the free states at ``z``."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return eq.evaluate(z)[0][free] / scale[free]


def generated_derivative(eq: Equivalent, model: CompiledModel):
    """``z -> dz/dt`` by the model's generated Python code (:mod:`rastflow.codegen`), about
    five times faster than the interpreted :class:`Equivalent`, where the two are the same
    function (bit for bit: the same kernels in the same order): no discrete block (whose
    outputs the generated code holds between hits, where the equivalent follows them at
    once) and no perturbed input; noise draws are zero as there. None otherwise."""
    if eq.inputs or any(b.discrete for b in model.blocks) or eq.n != model.n_states:
        return None
    from rastflow.codegen.generate import generate

    rhs = generate(model, "python").functions()[0]
    held, t = list(eq.template), eq.t

    def derivative(z: np.ndarray) -> np.ndarray:
        try:
            return rhs(t, z, held)
        except (ArithmeticError, ValueError, TypeError):
            # the interpreted equivalent decides (a complex power it reads as real, say)
            return eq.evaluate(z)[0]

    return derivative


def _solve(eq, model, free, z_start, scale, count, max_evaluations, tol):
    """:func:`steady_state`'s solve in the scaling ``scale``: (distance, scaled point,
    ``w -> z``, rounding floor)."""
    from rastflow.model.checks import state_sparsity
    from rastflow.solvers.jacobian import color_columns

    fast = generated_derivative(eq, model)
    derivative = fast if fast is not None else (lambda z: eq.evaluate(z)[0])

    def full(w: np.ndarray) -> np.ndarray:
        z = z_start.copy()
        z[free] = w * scale[free]
        return z

    def residual(w: np.ndarray) -> np.ndarray:
        count[0] += 1
        try:
            dz = derivative(full(w))
        except (ArithmeticError, ValueError):
            return np.full(free.size, np.nan)
        return dz[free] / scale[free]

    if eq.n > model.n_states:
        # discrete states read continuous outputs the wiring's pattern does not follow
        # (modes are held during the solve: the wiring's pattern stands)
        groups = [np.array([j]) for j in range(free.size)]
        sparsity = np.ones((free.size, free.size), dtype=bool)
    else:
        sparsity = state_sparsity(model)[np.ix_(free, free)]
        groups = color_columns(sparsity)

    def jac(w: np.ndarray) -> np.ndarray:
        out = np.zeros((free.size, free.size))
        for cols in groups:
            h = 1e-7 * np.maximum(np.abs(w[cols]), 1.0)
            wp, wm = w.copy(), w.copy()
            wp[cols] += h
            wm[cols] -= h
            diff = residual(wp) - residual(wm)
            for k, j in enumerate(cols):
                rows = np.flatnonzero(sparsity[:, j])
                out[rows, j] = diff[rows] / (2.0 * h[k])
        return out

    def distance(w: np.ndarray) -> float:
        """How far ``w`` is from the equilibrium, in state scales: the length of one
        Newton step (the residual alone would weigh a stiff pressure, whose derivative is
        E/V times a flow, a million times a slow position)."""
        r = residual(w)
        if not np.all(np.isfinite(r)):
            return np.inf
        jw = jac(w)
        if not np.all(np.isfinite(jw)):
            return np.inf
        step = np.linalg.lstsq(jw, r, rcond=None)[0]
        # what no step can remove (a derivative with no state to cancel it: an integrator
        # of a constant) counts as the distance it covers in one second
        unexplained = np.abs(r - jw @ step)
        rate = np.maximum(np.max(np.abs(jw), axis=1), 1.0)
        return float(max(np.max(np.abs(step)), np.max(unexplained / rate)))

    guess = z_start[free] / scale[free]
    best, best_err = None, np.inf
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        far = distance(guess) > 1e-3
    # far from rest, walk the dynamics towards it first (pseudo-transient continuation), so
    # Newton starts where it converges: downhill in the residual, which also reaches an
    # unstable rest; then, if that fails, following the settling through transients where
    # the residual rises (a loop whose command builds up over seconds), which reaches only a
    # stable one. Plain Newton after each walk: where the walk (or the guess) is near rest
    # it converges in a few steps, and scipy.optimize (half a second of imports) is needed
    # only when neither walk got there
    rounds = (False, True) if far else (False,)
    ends = []         # where each walk ended, for MINPACK
    for settle in rounds:
        w = guess
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            if far:
                w = _pseudo_transient(residual, jac, guess, settle=settle,
                                      at_rest=lambda v: distance(v) <= tol)
            tried, tried_err = _polish(w, distance(w), residual, jac, distance,
                                       steps=NEWTON_STEPS)
        if best is None or tried_err < best_err:
            best, best_err = tried, tried_err
        if best_err <= tol:
            break
        ends.append(w)
    if best_err > tol:
        best, best_err = _minpack(ends, best, best_err, residual, jac, distance,
                                  max_evaluations, tol)
    floor = 0.0 if best_err <= tol else _rounding_floor(best, residual, jac)
    return best_err, best, full, floor


def _minpack(ends, best, best_err, residual, jac, distance, max_evaluations, tol):
    """MINPACK from where each walk ended, in turn (a few Newton steps that lower the
    distance can still lead it astray): Powell's hybrid method, then Levenberg-Marquardt,
    each polished by Newton; the best point found, with ``best``, and its distance."""
    from scipy import optimize

    deferred = None   # a downhill walk's point, whose Levenberg-Marquardt was deferred
    for k, w in enumerate(ends):
        w_err = np.inf
        for method, options in (("hybr", {"xtol": 1e-14, "maxfev": max_evaluations}),
                                ("lm", {"xtol": 1e-15, "ftol": 1e-15,
                                        "maxiter": max_evaluations})):
            if method == "lm" and k < len(ends) - 1 and w_err > 1e-3:
                # Levenberg-Marquardt polishes a point near rest; from far it crawls
                # (thousands of iterations): the settling walk's point comes first, and if
                # that fails too, Levenberg-Marquardt from this point after all
                deferred = w
                continue
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                sol = optimize.root(residual, w, jac=jac, method=method, options=options)
                err = distance(sol.x)
            if err < w_err:
                w, w_err = sol.x, err
            w, w_err = _polish(w, w_err, residual, jac, distance)
            if w_err <= tol:
                break
        if w_err < best_err:
            best, best_err = w, w_err
        if best_err <= tol:
            return best, best_err
    if deferred is not None:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            sol = optimize.root(residual, deferred, jac=jac, method="lm",
                                options={"xtol": 1e-15, "ftol": 1e-15,
                                         "maxiter": max_evaluations})
            w, w_err = _polish(sol.x, distance(sol.x), residual, jac, distance)
        if w_err < best_err:
            best, best_err = w, w_err
    return best, best_err


def _rounding_floor(w, residual, jac, tries: int = 3) -> float:
    """The distance (one Newton step, in scales) that rounding alone puts at ``w``: the
    residual's change under perturbations of a few ulps, less its linear part, through the
    Jacobian; the largest of ``tries`` random sign patterns."""
    rng = np.random.default_rng(0)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        r0, jw = residual(w), jac(w)
        if not (np.all(np.isfinite(r0)) and np.all(np.isfinite(jw))):
            return 0.0
        worst = 0.0
        for _ in range(tries):
            delta = rng.choice((-1.0, 1.0), size=w.size) * 4.0 * np.finfo(float).eps \
                * np.maximum(np.abs(w), 1.0)
            noise = residual(w + delta) - r0 - jw @ delta
            if np.all(np.isfinite(noise)):
                step = np.linalg.lstsq(jw, noise, rcond=None)[0]
                worst = max(worst, float(np.max(np.abs(step))))
    return worst


def _polish(w, err, residual, jac, distance, steps: int = 4):
    """A few plain Newton steps (least squares, so a free direction stays put) after
    MINPACK stops: its own tests of convergence are relative to the iterate and can stop a
    stiff model a few 1e-9 of a scale short."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for _ in range(steps):
            r, jw = residual(w), jac(w)
            if not (np.all(np.isfinite(r)) and np.all(np.isfinite(jw))):
                break
            trial = w - np.linalg.lstsq(jw, r, rcond=None)[0]
            trial_err = distance(trial)
            if not trial_err < err:
                break
            w, err = trial, trial_err
    return w, err


def _started(model: CompiledModel, z: np.ndarray) -> CompiledModel:
    return with_z(model, z)
