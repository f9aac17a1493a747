"""The numba backend: generated model code and stepping loops compiled with ``numba.njit``.

:class:`JitModel` writes the numba dialect of the generated code (``rhs``, ``outputs``) and
the stepping loops (fixed-step RK4 and an adaptive Dormand-Prince 5(4) segment) into one
module file in the cache folder, named by the diagram's *structure* key, and compiles it
with ``njit(cache=True)``: a second run, or a run with other parameter values, loads the
machine code from disk instead of compiling. Block kernels are plain Python functions; they
(and the helpers they call, e.g. :mod:`rastflow.numerics`) are compiled as copies with their
globals swapped for compiled versions, so no block is written twice.

The loops run between major times (sample hits, log ticks, breakpoints); the engine keeps
discrete blocks, events and logging in Python, so a block numba cannot compile (one wrapping
filterpy, say) runs in Python at its sample hits while the continuous plant stays compiled.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import time
import types
from dataclasses import dataclass
from typing import Any

import numpy as np

from rastflow.codegen import GeneratedCode, Layout, generate, pack_held, pack_params
from rastflow.compile import CompiledModel
from rastflow.errors import RastflowError

LOOPS = '''

def batch_run(X, dt_ns, steps_per_tick, n_ticks, P, D, out, cols, n_signals, method):
    """Whole runs of every variant (row of X), parallel over variants: each thread takes
    variants and integrates them from 0 to the last log tick, logging the selected output
    columns at every tick. method 0 = RK4, 1 = Euler. Returns the final states."""
    for b in prange(X.shape[0]):
        x = X[b].copy()
        y = np.empty(n_signals)
        t_ns = 0
        outputs(0.0, x, P[b], D[b], y)
        for j in range(cols.shape[0]):
            out[b, 0, j] = y[cols[j]]
        for k in range(1, n_ticks):
            if method == 0:
                x = rk4_steps(x, t_ns, dt_ns, steps_per_tick, P[b], D[b])
            else:
                x = euler_steps(x, t_ns, dt_ns, steps_per_tick, P[b], D[b])
            t_ns += steps_per_tick * dt_ns
            outputs(t_ns / 1e9, x, P[b], D[b], y)
            for j in range(cols.shape[0]):
                out[b, k, j] = y[cols[j]]
        X[b] = x
    return X


def fd_jacobian(t, x, f0, p, d, color, n_colors, pattern, x_typ, J):
    """Forward-difference Jacobian into J, one f call per column group (colour)."""
    n = x.shape[0]
    dx = np.empty(n)
    for j in range(n):
        dx[j] = 1.4901161193847656e-08 * max(abs(x[j]), x_typ[j])
    for c in range(n_colors):
        xp = x.copy()
        for j in range(n):
            if color[j] == c:
                xp[j] = x[j] + dx[j]
        fp = rhs(t, xp, p, d)
        for j in range(n):
            if color[j] == c:
                for i in range(n):
                    J[i, j] = (fp[i] - f0[i]) / dx[j] if pattern[i, j] else 0.0
    return n_colors


def rosenbrock_segment(x, t, t_stop, h, rtol, atol, h_min, h_max, p, d, J, have_J, age,
                       color, n_colors, pattern, x_typ, ta, tc, tm, te, alpha_sum, gamma,
                       max_steps):
    """Rosenbrock-W ROS34PW2 (order 3, embedded 2) from t to exactly t_stop.

    The Jacobian J (n, n) is an argument and comes back: it is kept across calls (sample
    hits) and recomputed only on the first step, after a rejection with an aged J, or every
    60 accepted steps; a W-method keeps its order with a stale J. The stage matrix
    I/(h gamma) - J is factored (here: inverted) once per step size. Returns
    (x, h, J, have_J, age, steps, rejected, nfev, njev, nlu, status).
    """
    n = x.shape[0]
    steps = 0
    rejected = 0
    nfev = 0
    njev = 0
    nlu = 0
    u = np.empty((4, n))
    eye = np.eye(n)
    while t < t_stop:
        if steps >= max_steps:
            return x, h, J, have_J, age, steps, rejected, nfev, njev, nlu, 3
        hh = min(h, h_max)
        landing = t + hh * 1.01 >= t_stop
        if landing:
            hh = t_stop - t
        f0 = rhs(t, x, p, d)
        nfev += 1
        if not have_J or age >= 60:
            nfev += fd_jacobian(t, x, f0, p, d, color, n_colors, pattern, x_typ, J)
            njev += 1
            have_J = True
            age = 0
        W = np.linalg.inv(eye / (hh * gamma) - J)
        nlu += 1
        finite = True
        for i in range(4):
            if i == 0:
                r = f0.copy()
            else:
                xi = x.copy()
                for j in range(i):
                    xi += ta[i, j] * u[j]
                fi = rhs(t + alpha_sum[i] * hh, xi, p, d)
                nfev += 1
                r = fi.copy()
                for j in range(i):
                    r += (tc[i, j] / hh) * u[j]
            u[i] = W @ r
        x_new = x.copy()
        err = np.zeros(n)
        for i in range(4):
            x_new += tm[i] * u[i]
            err += te[i] * u[i]
        acc = 0.0
        for i in range(n):
            if not np.isfinite(x_new[i]):
                finite = False
            sc = atol[i] + rtol * max(abs(x[i]), abs(x_new[i]))
            q = err[i] / sc
            acc += q * q
        err_norm = np.sqrt(acc / max(n, 1)) if finite else np.inf
        if err_norm <= 1.0:
            fac = 5.0 if err_norm == 0.0 else min(5.0, max(0.2, 0.9 * err_norm ** (-1.0 / 3.0)))
            h_next = hh * fac
            if landing:
                h_next = max(h_next, h)
            t = t_stop if landing else t + hh
            x = x_new
            steps += 1
            age += 1
            h = h_next
        else:
            rejected += 1
            if age > 0:
                have_J = False
            h = hh * (0.25 if not finite else max(0.2, 0.9 * err_norm ** (-1.0 / 3.0)))
            if h < h_min or h < 1e-15 * max(abs(t), 1.0):
                status = 2 if not finite else 1
                return x, h, J, have_J, age, steps, rejected, nfev, njev, nlu, status
    return x, h, J, have_J, age, steps, rejected, nfev, njev, nlu, 0


def dopri5_segment(x, t, t_stop, h, rtol, atol, h_min, h_max, p, d, f0, have_f0,
                   err_prev, max_steps):
    """Adaptive Dormand-Prince 5(4) from t to exactly t_stop.

    PI step control (Hairer: alpha = 0.7/5, beta = 0.4/5), safety 0.9, factor in [0.2, 10];
    RMS error norm with scale atol + rtol*max(|x|, |x_new|). Returns
    (x, h, f_last, err_prev, steps, rejected, nfev, status) with status 0 ok, 1 step too
    small, 2 non-finite, 3 too many steps.
    """
    c2 = 1.0 / 5.0
    c3 = 3.0 / 10.0
    c4 = 4.0 / 5.0
    c5 = 8.0 / 9.0
    a21 = 1.0 / 5.0
    a31 = 3.0 / 40.0
    a32 = 9.0 / 40.0
    a41 = 44.0 / 45.0
    a42 = -56.0 / 15.0
    a43 = 32.0 / 9.0
    a51 = 19372.0 / 6561.0
    a52 = -25360.0 / 2187.0
    a53 = 64448.0 / 6561.0
    a54 = -212.0 / 729.0
    a61 = 9017.0 / 3168.0
    a62 = -355.0 / 33.0
    a63 = 46732.0 / 5247.0
    a64 = 49.0 / 176.0
    a65 = -5103.0 / 18656.0
    b1 = 35.0 / 384.0
    b3 = 500.0 / 1113.0
    b4 = 125.0 / 192.0
    b5 = -2187.0 / 6784.0
    b6 = 11.0 / 84.0
    e1 = 71.0 / 57600.0
    e3 = -71.0 / 16695.0
    e4 = 71.0 / 1920.0
    e5 = -17253.0 / 339200.0
    e6 = 22.0 / 525.0
    e7 = -1.0 / 40.0
    n = x.shape[0]
    steps = 0
    rejected = 0
    nfev = 0
    # stage derivatives and work vectors allocated once per segment, filled in place
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    k5 = np.empty(n)
    k6 = np.empty(n)
    k7 = np.empty(n)
    xs = np.empty(n)
    x = x.copy()
    x_new = np.empty(n)
    if have_f0:
        k1[:] = f0
    else:
        rhs_into(t, x, p, d, k1)
        nfev += 1
    while t < t_stop:
        if steps >= max_steps:
            return x, h, k1, err_prev, steps, rejected, nfev, 3
        hh = min(h, h_max)
        landing = t + hh * 1.01 >= t_stop
        if landing:
            hh = t_stop - t
        for i in range(n):
            xs[i] = x[i] + hh * (a21 * k1[i])
        rhs_into(t + c2 * hh, xs, p, d, k2)
        for i in range(n):
            xs[i] = x[i] + hh * (a31 * k1[i] + a32 * k2[i])
        rhs_into(t + c3 * hh, xs, p, d, k3)
        for i in range(n):
            xs[i] = x[i] + hh * (a41 * k1[i] + a42 * k2[i] + a43 * k3[i])
        rhs_into(t + c4 * hh, xs, p, d, k4)
        for i in range(n):
            xs[i] = x[i] + hh * (a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i])
        rhs_into(t + c5 * hh, xs, p, d, k5)
        for i in range(n):
            xs[i] = x[i] + hh * (a61 * k1[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i]
                                 + a65 * k5[i])
        rhs_into(t + hh, xs, p, d, k6)
        for i in range(n):
            x_new[i] = x[i] + hh * (b1 * k1[i] + b3 * k3[i] + b4 * k4[i] + b5 * k5[i]
                                    + b6 * k6[i])
        rhs_into(t + hh, x_new, p, d, k7)
        nfev += 6
        acc = 0.0
        finite = True
        for i in range(n):
            err_i = hh * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i]
                          + e7 * k7[i])
            sc = atol[i] + rtol * max(abs(x[i]), abs(x_new[i]))
            q = err_i / sc
            acc += q * q
            if not np.isfinite(x_new[i]):
                finite = False
        err_norm = np.sqrt(acc / max(n, 1)) if finite else np.inf
        if err_norm <= 1.0:
            if err_norm == 0.0:
                fac = 10.0
            else:
                fac = 0.9 * err_norm ** (-0.7 / 5.0) * max(err_prev, 1e-4) ** (0.4 / 5.0)
                fac = min(10.0, max(0.2, fac))
            h_next = hh * fac
            if landing:
                h_next = max(h_next, h)
            t = t_stop if landing else t + hh
            x[:] = x_new
            k1[:] = k7
            err_prev = max(err_norm, 1e-4)
            steps += 1
            h = h_next
        else:
            rejected += 1
            if not finite:
                h = hh * 0.25
            else:
                h = hh * max(0.2, 0.9 * err_norm ** (-0.2))
            if h < h_min or h < 1e-15 * max(abs(t), 1.0):
                status = 2 if not finite else 1
                return x, h, k1, err_prev, steps, rejected, nfev, status
    return x, h, k1, err_prev, steps, rejected, nfev, 0
'''


_PRELUDE = "import numpy as np\nfrom numba import prange\n\n"
_SERIAL = ("rhs_s", "rhs", "rhs_into", "outputs", "rk4_steps", "euler_steps", "dopri5_segment",
           "fd_jacobian", "rosenbrock_segment")
_PARALLEL = ("batch_run",)


def numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def cache_dir() -> str:
    """Where generated modules and numba's machine code live (``RASTFLOW_CACHE`` or
    ``~/.cache/rastflow``)."""
    root = os.environ.get("RASTFLOW_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "rastflow")
    path = os.path.join(root, "generated")
    os.makedirs(path, exist_ok=True)
    return path


def _jitify(fn, memo: dict, numba):
    """A numba-compiled copy of ``fn`` whose global plain-Python functions are compiled
    copies too (recursively); modules, constants and numba dispatchers pass through."""
    if fn in memo:
        return memo[fn]
    if hasattr(fn, "py_func"):  # already a dispatcher
        memo[fn] = fn
        return fn
    globs = dict(fn.__globals__)
    for name in fn.__code__.co_names:
        obj = globs.get(name)
        if isinstance(obj, types.FunctionType) and obj is not fn:
            globs[name] = _jitify(obj, memo, numba)
    copy = types.FunctionType(fn.__code__, globs, fn.__name__, fn.__defaults__,
                              fn.__closure__)
    compiled = numba.njit(cache=True)(copy)
    memo[fn] = compiled
    globs[fn.__name__] = compiled
    return compiled


@dataclass
class JitModel:
    """Compiled ``rhs``/``outputs`` and loops of one diagram structure."""

    code: GeneratedCode
    module: Any
    compile_s: float

    @property
    def layout(self) -> Layout:
        return self.code.layout

    def __getattr__(self, name: str):
        if name in _SERIAL + _PARALLEL:
            return getattr(self.module, name)
        raise AttributeError(name)

    def params(self, env) -> np.ndarray:
        return pack_params(env, self.code.layout)

    def held(self, env) -> np.ndarray:
        return pack_held(env, self.code.layout)

    @classmethod
    def for_model(cls, model: CompiledModel) -> JitModel:
        code = generate(model, "numba")
        if not code.jittable:
            raise RastflowError(f"the numba backend cannot compile `{model.name}`: "
                                f"{'; '.join(code.reasons)}; use backend: python")
        return _load(code)


_LOADED: dict[str, JitModel] = {}


def _load(code: GeneratedCode) -> JitModel:
    cached = _LOADED.get(code.key)
    if cached is not None:
        return cached
    try:
        import numba
    except ImportError:
        raise RastflowError("backend `numba` needs numba: pip install 'rastflow[fast]'") \
            from None
    t0 = time.perf_counter()
    name = f"rastflow_gen_{code.key[:24]}"
    path = os.path.join(cache_dir(), name + ".py")
    source = code.source + LOOPS
    if not os.path.exists(path) or _read(path) != source:
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(_PRELUDE + source)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    memo: dict = {}
    for gname, mod, qualname in code.kernels:
        from rastflow.codegen import _resolve

        setattr(module, gname, _jitify(_resolve(mod, qualname), memo, numba))
    spec.loader.exec_module(module)
    sys.modules[name] = module
    for fname in _SERIAL:
        setattr(module, fname, numba.njit(cache=True)(getattr(module, fname)))
    for fname in _PARALLEL:
        setattr(module, fname, numba.njit(cache=True, parallel=True)(getattr(module, fname)))
    jm = JitModel(code, module, time.perf_counter() - t0)
    _LOADED[code.key] = jm
    return jm


def _read(path: str) -> str:
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    return text.removeprefix(_PRELUDE)
