"""Linearization at an operating point: a python-control ``StateSpace`` of any diagram.

``linearize(model, inputs=[...], outputs=[...], open_at=PORT, at=...)`` differentiates the
model's continuous equivalent (:mod:`rastflow.analysis.equivalent`: states ``z = [x, xd]``,
discrete blocks as ``(update - xd) / T``, the hold's T/2 delay left out) at the operating
point:

* **inputs** are perturbations summed into named block input ports (``controller.u``), so a
  diagram without external inputs can be analysed; ``open_at`` cuts a loop at a port (the
  port reads its driver's operating value plus the input) and, unless outputs are named,
  returns the driver's signal: the loop's return. The loop gain in the negative-feedback
  convention is then ``L = -G`` (:func:`loop_gain`);
* **outputs** are named signals (``block.port``, aliases too);
* **at** is ``"steady"`` (the equilibrium of :func:`rastflow.analysis.steady.steady_state`
  with the diagram's pins), ``"initial"`` (the diagram's own initial state), a
  :class:`~rastflow.analysis.steady.SteadyState`, or a state vector ``z``; ``t`` freezes the
  inputs at that time (the "frozen-time" operating point; ``at="steady"`` then finds the
  rest under the inputs held at ``t``).

Derivatives: a complex step (``Im F(z + i h e_j) / h``, exact to rounding, no cancellation)
wherever every kernel on the path takes complex values, checked column by column against
central differences; a column whose complex step fails or disagrees (``abs``, ``sign`` and
other non-analytic kernels return a silently wrong imaginary part) uses the central
differences. The method of every column is kept in ``sys.derivative_method``.

The returned ``StateSpace`` carries the names (``states``, ``inputs``, ``outputs``; as
python-control reserves ``.``, ``mass.x`` is labelled ``mass:x``) and, as
extra attributes, their SI units (``state_units``, ``input_units``, ``output_units``), the
operating point ``z`` (``operating_point``), the frozen time ``t`` and the kinks
(``kinks``: where the model is not differentiable at the operating point, e.g. a servo
valve whose supply draw is ``|flow|`` at a centred spool; :func:`jacobian`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from rastflow.analysis.equivalent import (
    AnalysisError,
    Equivalent,
    state_atols,
    state_names,
    state_units,
    z_of,
)
from rastflow.model.compiled import CompiledModel

#: relative agreement a complex-step column must show with central differences
CS_AGREEMENT = 1e-5


def _scales(model: CompiledModel, z: np.ndarray) -> np.ndarray:
    """Per entry of ``z``: its ``atol`` x 1e3 or its magnitude, at least 1e-6."""
    return np.maximum(np.maximum(state_atols(model) * 1e3, np.abs(z)), 1e-6)


#: one-sided slopes that differ by more than this fraction of the larger mark a kink
KINK_TOLERANCE = 1e-3


def jacobian(eq: Equivalent, z: np.ndarray, method: str = "auto", kinks: list | None = None
             ) -> tuple[np.ndarray, list[str]]:
    """``d[F; G]/d[z; u]`` at ``(z, 0)``: an (n + p, n + m) matrix and, per column, the
    method that gave it (``complex-step`` or ``central``). ``method``: ``auto`` (complex
    step where it holds, see the module docstring), ``central`` or ``complex``.

    A list passed as ``kinks`` receives ``(column, row, forward, backward)`` wherever the
    one-sided slopes disagree (an ``abs``, a flow-direction branch at the operating point):
    the model is not differentiable there, the matrix holds the mean of the two slopes and
    a small-signal run follows neither side exactly."""
    n, m = eq.n, len(eq.inputs)
    u0 = np.zeros(m)
    # central steps: 1e-6 of a state's scale, its magnitude or its atol x 1e3, at least 1
    # in SI units (a smaller step loses a weak term, c v beside k x, to the rounding of
    # the strong one)
    atol = state_atols(eq.model)
    scale = np.concatenate([np.maximum(np.maximum(np.abs(z), atol * 1e3), 1.0),
                            np.maximum(np.abs(eq.op), 1.0) if m else np.zeros(0)])
    f0, y0 = eq.evaluate(z, u0)
    base = np.concatenate([f0, y0])
    rows = n + y0.size
    jac = np.zeros((rows, n + m))
    methods: list[str] = []

    def at(v: np.ndarray) -> np.ndarray:
        dz, y = eq.evaluate(v[:n], v[n:])
        return np.concatenate([dz, y])

    v0 = np.concatenate([z, u0])
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for j in range(n + m):
            h = 1e-6 * scale[j]
            vp, vm = v0.copy(), v0.copy()
            vp[j] += h
            vm[j] -= h
            fp, fm = at(vp), at(vm)
            central = (fp - fm) / (2.0 * h)
            if kinks is not None:
                fwd, bwd = (fp - base) / h, (base - fm) / h
                size = np.maximum(np.abs(fwd), np.abs(bwd))
                floor = 1e-9 * float(np.max(size, initial=0.0))
                # a one-sided slope rounds to ~eps |F| / h: no kink below 1e3 times that
                noise = 1e-13 * (np.abs(base) + np.abs(fp) + np.abs(fm)) / h
                gap = np.abs(fwd - bwd)
                suspects = np.flatnonzero((gap > KINK_TOLERANCE * size) & (size > floor)
                                          & (gap > noise))
                if suspects.size:
                    # curvature's gap halves with the step, a kink's stays
                    vp2, vm2 = v0.copy(), v0.copy()
                    vp2[j] += 0.5 * h
                    vm2[j] -= 0.5 * h
                    gap2 = np.abs(at(vp2) + at(vm2) - 2.0 * base) / (0.5 * h)
                    for i in suspects:
                        if gap2[i] > 0.75 * gap[i]:
                            kinks.append((j, int(i), float(fwd[i]), float(bwd[i])))
            column, used = central, "central"
            if method in ("auto", "complex"):
                hc = 1e-30 * scale[j]
                vc = v0.astype(complex)
                vc[j] += 1j * hc
                try:
                    cs = np.imag(at(vc)) / hc
                except (TypeError, ValueError, AttributeError):
                    cs = None
                if cs is not None and np.all(np.isfinite(cs)):
                    size = max(float(np.max(np.abs(central), initial=0.0)),
                               float(np.max(np.abs(cs), initial=0.0)))
                    if method == "complex" or (
                            float(np.max(np.abs(cs - central), initial=0.0))
                            <= CS_AGREEMENT * size + 1e-300):
                        column, used = cs, "complex-step"
                elif method == "complex":
                    raise AnalysisError(f"complex step fails on column {j}: a kernel on its "
                                        f"path does not take complex values")
            jac[:, j] = column
            methods.append(used)
    if not np.all(np.isfinite(jac)):
        bad = sorted({j for j in range(n + m) if not np.all(np.isfinite(jac[:, j]))})
        names = state_names(eq.model) + [i.name for i in eq.inputs]
        raise AnalysisError("the Jacobian is not finite in the columns of "
                            + ", ".join(f"`{names[j]}`" for j in bad[:6]))
    return jac, methods


def operating_point(model: CompiledModel, at: Any = "steady", *, t: float = 0.0,
                    pin: Sequence[str] | None = None) -> np.ndarray:
    """The state vector ``z = [x, xd]`` named by ``at`` (see the module docstring)."""
    from rastflow.analysis.steady import SteadyState, steady_state

    if isinstance(at, SteadyState):
        return np.asarray(at.z, dtype=float)
    if isinstance(at, str):
        if at == "initial":
            return z_of(model)
        if at == "steady":
            pins = tuple(model.simulation.get("pin") or ()) if pin is None else tuple(pin)
            return np.asarray(steady_state(model, pin=pins, t0=t).z, dtype=float)
        raise AnalysisError(f"at={at!r}: use 'steady', 'initial' or a state vector")
    z = np.asarray(at, dtype=float).reshape(-1)
    size = len(state_names(model))
    if z.size != size:
        raise AnalysisError(f"the state vector has {z.size} entries; the model has {size} "
                            f"(continuous then discrete)")
    return z


def linearize(model: CompiledModel, inputs: Sequence[str] = (), outputs: Sequence[str] = (),
              *, open_at: str | None = None, at: Any = "steady", t: float = 0.0,
              pin: Sequence[str] | None = None, method: str = "auto"):
    """The linear model of ``model`` at an operating point, as a ``control.StateSpace``
    (see the module docstring for ``inputs``, ``outputs``, ``open_at``, ``at`` and ``t``)."""
    import control

    opened = (open_at,) if open_at else ()
    if outputs and not inputs and not opened:
        raise AnalysisError("outputs need an input: name a port to perturb (inputs=[...]) "
                            "or a loop to open (open_at=...)")
    probe = Equivalent(model, t=t, inputs=tuple(inputs), opened=opened, outputs=())
    outs = list(outputs)
    if open_at and not outs:
        inp = probe.inputs[-1]
        driver = next((s.name for s in model.signals if s.slot == inp.driver_slot), None)
        if driver is None:
            raise AnalysisError(f"port `{open_at}` has no driving signal to return")
        outs = [driver]
    eq = Equivalent(model, t=t, inputs=tuple(inputs), opened=opened, outputs=tuple(outs))
    z = operating_point(model, at, t=t, pin=pin)
    eq.at(z)
    kinks: list = []
    jac, methods = jacobian(eq, z, method, kinks)
    n = eq.n
    a, b = jac[:n, :n], jac[:n, n:]
    c, d = jac[n:, :n], jac[n:, n:]
    names = state_names(model)
    in_names = [i.name for i in eq.inputs]
    out_names = [s.name for s in eq.outputs]
    sys = control.ss(a, b, c, d, states=[label(x) for x in names],
                     inputs=[label(x) for x in in_names], outputs=[label(x) for x in out_names],
                     name=model.name)
    sys.state_units = state_units(model)
    sys.input_units = [i.unit for i in eq.inputs]
    sys.output_units = [s.unit for s in eq.outputs]
    sys.operating_point = z
    sys.t = float(t)
    sys.derivative_method = dict(zip(names + in_names, methods, strict=True))
    sys.sample_periods = sorted({blk.period_ns * 1e-9 for blk in model.blocks
                                 if blk.discrete})
    columns = names + in_names
    rows = names + out_names
    sys.kinks = [{"column": columns[j], "row": rows[i], "forward": f, "backward": b}
                 for j, i, f, b in kinks]
    return sys


def label(name: str) -> str:
    """python-control reserves ``.`` in signal names: ``mass.x`` is labelled ``mass:x``."""
    return name.replace(".", ":")


def loop_gain(sys):
    """``L = -G`` of a loop opened with ``open_at`` (negative-feedback convention: the
    closed loop is ``1 / (1 + L)``)."""
    return -sys


def modes(sys) -> list[dict[str, Any]]:
    """The poles with their damping ratio, natural frequency (Hz) and the states that take
    part (participation factors |v_i w_i| normalized per mode, largest first)."""
    a = np.asarray(sys.A)
    if a.size == 0:
        return []
    eig, right = np.linalg.eig(a)
    left = np.linalg.inv(right).T
    names = list(sys.state_labels)
    out = []
    # a pole this much smaller than the largest is zero to the eigensolver's accuracy (a
    # pinned or pressure-level integrator comes out as +-4e-14 beside poles of 5000 1/s):
    # shown as 0, not as an unstable pole of damping -1
    floor = 1e-12 * float(np.max(np.abs(eig)))
    eig = np.where(np.abs(eig) <= floor, 0.0, eig)
    order = np.lexsort((np.abs(eig.imag), -eig.real))
    for k in order:
        lam = eig[k]
        if lam.imag < -1e-12 * max(abs(lam), 1.0):
            continue   # one of each conjugate pair
        p = np.abs(right[:, k] * left[:, k])
        p = p / p.sum() if p.sum() > 0 else p
        wn = abs(lam)
        zeta = -lam.real / wn if wn > 0 else 1.0
        top = np.argsort(-p)
        out.append({
            "pole": [float(lam.real), float(lam.imag)],
            "damping": float(zeta),
            "frequency_hz": float(wn / (2 * np.pi)),
            "stable": bool(lam.real < 0),
            "states": [{"state": names[i], "participation": float(p[i])}
                       for i in top[:4] if p[i] >= 0.05],
        })
    return out


def frequency_response(sys, f_hz: np.ndarray) -> np.ndarray:
    """``C (j w I - A)^-1 B + D`` at the frequencies ``f_hz``: shape (len(f), p, m); solved
    on the state space at each frequency (no transfer-function polynomials, whose
    coefficients lose all accuracy at the RA model's 24 states)."""
    a, b = np.asarray(sys.A), np.asarray(sys.B)
    c, d = np.asarray(sys.C), np.asarray(sys.D)
    n = a.shape[0]
    out = np.empty((len(f_hz), c.shape[0], b.shape[1]), dtype=complex)
    eye = np.eye(n)
    for k, f in enumerate(np.asarray(f_hz, dtype=float)):
        s = 2j * np.pi * f
        out[k] = (c @ np.linalg.solve(s * eye - a, b) if n else 0.0) + d
    return out


def frequency_grid(sys, points: int = 1500) -> np.ndarray:
    """Frequencies (Hz) that span the model's poles: a decade below the slowest nonzero one
    (at most 0.01 Hz) to a decade above the fastest (at most 100 kHz)."""
    eig = np.abs(np.linalg.eigvals(np.asarray(sys.A))) / (2 * np.pi) if sys.nstates else []
    eig = np.asarray([e for e in eig if e > 1e-9])
    lo = min(0.01, eig.min() / 10) if eig.size else 0.01
    hi = min(max(eig.max() * 10, 10.0), 1e5) if eig.size else 100.0
    return np.logspace(np.log10(lo), np.log10(hi), points)


def margins(loop, f_hz: np.ndarray | None = None) -> dict[str, float]:
    """Gain and phase margins of a SISO loop gain ``L`` (closed loop ``1 / (1 + L)``) and
    their crossover frequencies, in dB, degrees and Hz: the crossings of ``|L| = 1`` and of
    the negative real axis found on a dense grid and refined by Brent's method on the
    state-space response; the smallest margin of each kind is reported (inf if none)."""
    from scipy.optimize import brentq

    if loop.ninputs != 1 or loop.noutputs != 1:
        raise AnalysisError("margins need a loop with one input and one output")
    f = frequency_grid(loop, 3000) if f_hz is None else np.asarray(f_hz, dtype=float)

    def resp(freq: float) -> complex:
        return complex(frequency_response(loop, np.array([freq]))[0, 0, 0])

    h = frequency_response(loop, f)[:, 0, 0]
    out = {"gain_margin_db": float("inf"), "phase_margin_deg": float("inf"),
           "phase_crossover_hz": float("nan"), "gain_crossover_hz": float("nan")}
    logmag = np.log(np.maximum(np.abs(h), 1e-300))
    for k in np.flatnonzero(np.sign(logmag[:-1]) * np.sign(logmag[1:]) < 0):
        fc = brentq(lambda x: np.log(abs(resp(x))), f[k], f[k + 1], xtol=1e-12 * f[k])
        pm = (np.degrees(np.angle(resp(fc))) + 360.0) % 360.0 - 180.0
        if abs(pm) < abs(out["phase_margin_deg"]):
            out["phase_margin_deg"], out["gain_crossover_hz"] = float(pm), float(fc)
    im = h.imag
    for k in np.flatnonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0):
        if h[k].real >= 0 and h[k + 1].real >= 0:
            continue
        fp = brentq(lambda x: resp(x).imag, f[k], f[k + 1], xtol=1e-12 * f[k])
        value = resp(fp)
        if value.real >= 0:
            continue
        gm = -20.0 * np.log10(abs(value))
        if abs(gm) < abs(out["gain_margin_db"]):
            out["gain_margin_db"], out["phase_crossover_hz"] = float(gm), float(fp)
    return out


def bandwidth(sys, f_hz: np.ndarray | None = None) -> float:
    """The -3 dB bandwidth (Hz) of a SISO system: the lowest frequency where its gain falls
    to 1/sqrt(2) of its low-frequency gain (taken at 1e-3 of the bottom of the grid,
    ``frequency_grid``, itself a decade below the slowest pole), refined by Brent's method;
    inf if it never does."""
    from scipy.optimize import brentq

    if sys.ninputs != 1 or sys.noutputs != 1:
        raise AnalysisError("a bandwidth needs a system with one input and one output")
    f = frequency_grid(sys, 3000) if f_hz is None else np.asarray(f_hz, dtype=float)
    mag = np.abs(frequency_response(sys, f)[:, 0, 0])
    low = abs(complex(frequency_response(sys, np.array([f[0] * 1e-3]))[0, 0, 0]))
    target = low / np.sqrt(2.0)
    below = np.flatnonzero(mag < target)
    if not below.size:
        return float("inf")
    k = int(below[0])
    if k == 0:
        return float(f[0])

    def gap(x: float) -> float:
        return abs(complex(frequency_response(sys, np.array([x]))[0, 0, 0])) - target

    return float(brentq(gap, f[k - 1], f[k], xtol=1e-12 * f[k]))
