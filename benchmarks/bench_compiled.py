"""Compiled execution against hand-written code: the issue's five targets, side by side.

Run:  python benchmarks/bench_compiled.py [--quick] [--no-peers] [--no-cold]

Model: ``diagrams/benchmarks/winch_servo.yaml`` (22 generic blocks, 6 states), t_end 20 s
(``--quick``: 2 s, a smoke run without the F(20 s) checks). Every timing is the best of
three runs (``--repeats``) after an untimed warm-up (numba compilation), measured in this
one run; each target prints its ratio and PASS or FAIL, and a timing split of rastflow's
wall time so a failure shows where the time goes.

1. *RK4 dt 1e-4, numba backend, within 3x of a hand-written numba RK4*: ``rastflow.
   simulate(backend="numba")`` logging ``cable.y`` at 1 Hz against an ``@njit`` RK4 over
   scalar locals (no allocation per step, the same equations, zero initial state and
   tension log as ``peers.rk4_pure``). Both F(20 s) must agree with 1398.995 N to 5
   significant digits. Compile time is shown separately: rastflow's first run in a fresh
   process with an empty cache (a temporary ``RASTFLOW_CACHE`` and ``NUMBA_CACHE_DIR``),
   and its load time from that (then warm) cache in a second fresh process.
2. *Dopri5 rtol 1e-6, numba backend, within 3x of a hand-written numba Dopri5*: against an
   array-based ``@njit`` Dormand-Prince 5(4) written from the method's tableau (Dormand and
   Prince 1980), with the step-size controller constants of rastflow's compiled segment
   loop (PI: alpha 0.7/5, beta 0.4/5, safety 0.9, factor in [0.2, 10]; RMS error norm over
   atol + rtol max(|x|, |x_new|); Hairer's initial step). Steps, RHS evaluations and errors
   are shown; where the step counts differ by more than 10% (or with ``--sweep``) the two
   are also compared at equal achieved accuracy (an rtol sweep of both, wall time
   interpolated log-log at the error on F(t_end) rastflow reaches at rtol 1e-6).
3. *Python backend (no numba), RK4 dt 1e-4: at least 20x faster than bdsim and PathSim and
   within 2x of the hand-written pure-Python RK4* (``peers.rk4_pure``). rastflow runs with
   ``backend="python"`` in a subprocess where ``import numba`` fails, so nothing compiled
   can be used. bdsim has no fixed-step integrator (its runner always calls
   ``solve_ivp``): its row is RK45 at rtol 1e-6 over the same 20 s, so its ratio compares
   wall times at unequal work (its RHS evaluations are shown). PathSim runs its ``RK4`` at
   dt 1e-4 over 2 s (``--pathsim-t-end``; 20 s takes ~2.5 min per run) against rastflow's
   python backend over the same 2 s.
4. *100 variants (cable stiffness k from 0.8x to 1.2x): batched run within 2x of the
   hand-written numba doing 100 sequential runs*: ``rastflow.simulate_batch({"k": ...},
   backend="numba")`` RK4 dt 1e-4 logging ``cable.y`` at 100 Hz (its loop is parallel over
   the variants on the machine's cores) against the hand-written numba RK4 called 100
   times, logging F at 100 Hz. The final tensions of every variant must agree.
5. *Engine overhead per block per evaluation*, chains of N integrators fed by a constant
   (``bench_engine.chain_yaml``): one RHS evaluation through the ``Evaluator`` on the
   interpreted, python (generated) and numba backends, and inside the compiled RK4 loop (a
   fixed-step run logging two ticks, minus a 10-step run, over the difference in RHS
   evaluations); ``time = a + b N`` fitted by least squares on relative error, b the
   per-block constant, with R^2 and the largest relative residual (PASS: every point within
   25% of the line). N = 10, 100, 1000 for the interpreted and python backends
   (``--chain-sizes``) and 10, 100, 300 for numba (``--numba-chain-sizes``): the numba
   backend's generated code is unrolled over the states, and a cold compile of the N = 1000
   chain takes about 9 minutes (N = 300: ~30 s); once cached, add 1000.

``--only 1,3`` runs some targets; ``--quick`` is a smoke run (2 s, one repeat, small
chains, no F checks, ~35 s); a full run takes 2-3 minutes on a warm cache (PathSim and the
python backend are most of it), plus ~45 s the first time (numba compiles the N = 100 and
300 chains).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import os
import pstats
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)

import peers  # noqa: E402 - the sibling modules, after the path is set
from bench_engine import chain_yaml  # noqa: E402
from bench_solvers import versions  # noqa: E402

DIAGRAM = os.path.join(ROOT, "diagrams", "benchmarks", "winch_servo.yaml")
DT = 1e-4
RTOL = 1e-6
ATOL = 1e-9
#: F(t_end) must agree with the reference to this relative difference ("5 digits").
AGREE_REL = 1e-5
N_VARIANTS = 100
#: rtols of the equal-accuracy sweep of the two Dopri5s.
SWEEP_RTOLS = tuple(10.0 ** (-k / 2) for k in range(8, 19))


# -- timing helpers ------------------------------------------------------------------------
def best_of(run: Callable[[], object], repeats: int) -> tuple[float, object]:
    """(fastest wall time, that run's result) over ``repeats`` calls of ``run``."""
    best, result = math.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        out = run()
        wall = time.perf_counter() - start
        if wall < best:
            best, result = wall, out
    return best, result


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def agrees(value: float, ref: float) -> bool:
    return abs(value - ref) <= AGREE_REL * abs(ref)


@dataclass
class Target:
    name: str
    ok: bool
    summary: str


# -- hand-written numba code of the winch-servo equations ----------------------------------
def build_hand_numba() -> SimpleNamespace:
    """The winch-servo equations of ``peers.winch_rhs`` as hand-written ``@njit`` code.

    ``rk4(n_ticks, steps_per_tick, dt, stiffness, log)``: classical RK4 over six scalar
    locals, no allocation in the loop, step times ``k*dt``; ``log[j]`` is the tension at
    ``t = j * steps_per_tick * dt``. ``dopri5(t_end, rtol, atol, stiffness, a, b, c, e,
    max_steps)``: Dormand-Prince 5(4) over arrays (stage matrix allocated once), returns
    (state, steps, rejected, RHS evaluations). The cable stiffness is an argument (the batch
    target varies it); every other constant is compiled in.
    """
    from numba import njit

    w2 = peers.OMEGA_V * peers.OMEGA_V
    c2 = 2.0 * peers.ZETA_V * peers.OMEGA_V
    radius, c_cable = peers.RADIUS, peers.CABLE_DAMPING
    amplitude, v_omega = peers.V_AMPLITUDE, peers.V_OMEGA
    setpoint, kp, ki = peers.SETPOINT, peers.KP, peers.KI
    act_gain, drive, damping = peers.ACT_GAIN, peers.DRIVE_GAIN, peers.DAMPING
    inertia = peers.INERTIA

    @njit
    def rhs(t, y, y_dot, x, omega, stretch, integral, stiffness):
        stretch_rate = radius * omega - amplitude * math.sin(v_omega * t)
        tension = stiffness * stretch + c_cable * stretch_rate
        error = setpoint - tension
        return (y_dot, w2 * (kp * error + ki * integral - y) - c2 * y_dot, act_gain * y,
                (drive * x - tension * radius - damping * omega) / inertia, stretch_rate,
                error)

    @njit
    def tension_of(t, omega, stretch, stiffness):
        return stiffness * stretch + c_cable * (radius * omega - amplitude * math.sin(
            v_omega * t))

    @njit
    def rk4(n_ticks, steps_per_tick, dt, stiffness, log):
        half, sixth = 0.5 * dt, dt / 6.0
        y = y_dot = x = omega = stretch = integral = 0.0
        log[0] = tension_of(0.0, omega, stretch, stiffness)
        k = 0
        for j in range(1, n_ticks):
            for _ in range(steps_per_tick):
                t = k * dt
                a0, a1, a2, a3, a4, a5 = rhs(t, y, y_dot, x, omega, stretch, integral,
                                             stiffness)
                b0, b1, b2, b3, b4, b5 = rhs(t + half, y + half * a0, y_dot + half * a1,
                                             x + half * a2, omega + half * a3,
                                             stretch + half * a4, integral + half * a5,
                                             stiffness)
                c0, c1, c2_, c3, c4, c5 = rhs(t + half, y + half * b0, y_dot + half * b1,
                                              x + half * b2, omega + half * b3,
                                              stretch + half * b4, integral + half * b5,
                                              stiffness)
                d0, d1, d2, d3, d4, d5 = rhs(t + dt, y + dt * c0, y_dot + dt * c1,
                                             x + dt * c2_, omega + dt * c3,
                                             stretch + dt * c4, integral + dt * c5,
                                             stiffness)
                y += sixth * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
                y_dot += sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
                x += sixth * (a2 + 2.0 * b2 + 2.0 * c2_ + d2)
                omega += sixth * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
                stretch += sixth * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
                integral += sixth * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
                k += 1
            log[j] = tension_of(k * dt, omega, stretch, stiffness)
        return log

    @njit
    def rhs_into(t, s, stiffness, out):
        stretch_rate = radius * s[3] - amplitude * math.sin(v_omega * t)
        tension = stiffness * s[4] + c_cable * stretch_rate
        error = setpoint - tension
        out[0] = s[1]
        out[1] = w2 * (kp * error + ki * s[5] - s[0]) - c2 * s[1]
        out[2] = act_gain * s[0]
        out[3] = (drive * s[2] - tension * radius - damping * s[3]) / inertia
        out[4] = stretch_rate
        out[5] = error

    @njit
    def rms_scaled(v, x, rtol, atol):
        acc = 0.0
        for i in range(v.shape[0]):
            q = v[i] / (atol + rtol * abs(x[i]))
            acc += q * q
        return math.sqrt(acc / v.shape[0])

    @njit
    def dopri5(t_end, rtol, atol, stiffness, a, b, c, e, max_steps):
        n = 6
        x = np.zeros(n)
        stage = np.empty(n)
        k = np.empty((7, n))
        rhs_into(0.0, x, stiffness, k[0])
        nfev = 1
        # initial step: Hairer, Norsett, Wanner, Solving ODEs I, II.4 (order 5)
        d0 = rms_scaled(x, x, rtol, atol)
        d1 = rms_scaled(k[0], x, rtol, atol)
        h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
        for i in range(n):
            stage[i] = x[i] + h0 * k[0, i]
        rhs_into(h0, stage, stiffness, k[1])
        nfev += 1
        for i in range(n):
            stage[i] = k[1, i] - k[0, i]
        d2 = rms_scaled(stage, x, rtol, atol) / h0
        big = max(d1, d2)
        h1 = max(1e-6, h0 * 1e-3) if big <= 1e-15 else (0.01 / big) ** 0.2
        h = min(100.0 * h0, h1)
        t = 0.0
        err_prev = 1e-4
        steps = 0
        rejected = 0
        while t < t_end and steps < max_steps:
            landing = t + 1.01 * h >= t_end
            hh = t_end - t if landing else h
            for s in range(1, 7):  # stage 7 (s = 6) is at the new point: a[6] = b (FSAL)
                for i in range(n):
                    acc = 0.0
                    for j in range(s):
                        acc += a[s, j] * k[j, i]
                    stage[i] = x[i] + hh * acc
                rhs_into(t + c[s] * hh, stage, stiffness, k[s])
            nfev += 6
            acc = 0.0
            for i in range(n):
                err = 0.0
                for j in range(7):
                    err += e[j] * k[j, i]
                q = hh * err / (atol + rtol * max(abs(x[i]), abs(stage[i])))
                acc += q * q
            err_norm = math.sqrt(acc / n)
            if err_norm <= 1.0:
                if err_norm == 0.0:
                    fac = 10.0
                else:
                    fac = 0.9 * err_norm ** (-0.7 / 5.0) * err_prev ** (0.4 / 5.0)
                    fac = min(10.0, max(0.2, fac))
                t = t_end if landing else t + hh
                x[:] = stage
                k[0] = k[6]
                err_prev = max(err_norm, 1e-4)
                steps += 1
                h = max(hh * fac, h) if landing else hh * fac
            else:
                rejected += 1
                h = hh * (0.25 if not math.isfinite(err_norm) else
                          max(0.2, 0.9 * err_norm ** -0.2))
                if h < 1e-15 * max(abs(t), 1.0):
                    break
        return x, steps, rejected, nfev

    return SimpleNamespace(rk4=rk4, dopri5=dopri5, tableau=dormand_prince_tableau())


def dormand_prince_tableau() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, b, c, e) of Dormand-Prince 5(4) with the FSAL row: A[6] = b; e = b - b_hat."""
    a = np.zeros((7, 7))
    a[1, :1] = [1 / 5]
    a[2, :2] = [3 / 40, 9 / 40]
    a[3, :3] = [44 / 45, -56 / 15, 32 / 9]
    a[4, :4] = [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]
    a[5, :5] = [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]
    b = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0])
    a[6, :] = b
    b_hat = np.array([5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200,
                      187 / 2100, 1 / 40])
    c = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1, 1])
    return a, b, c, b - b_hat


def hand_rk4(hand, t_end: float, log_rate: float, stiffness: float = peers.STIFFNESS
             ) -> np.ndarray:
    """The hand-written numba RK4 over [0, t_end]; tensions at ``log_rate``."""
    steps_per_tick = round(1.0 / (log_rate * DT))
    n_ticks = round(t_end / (steps_per_tick * DT)) + 1
    return hand.rk4(n_ticks, steps_per_tick, DT, stiffness, np.empty(n_ticks))


def hand_dopri5(hand, t_end: float, rtol: float) -> peers.PeerRun:
    a, b, c, e = hand.tableau
    start = time.perf_counter()
    x, steps, rejected, nfev = hand.dopri5(t_end, rtol, ATOL, peers.STIFFNESS, a, b, c, e,
                                           10_000_000)
    wall = time.perf_counter() - start
    return peers.PeerRun(peers.winch_tension(t_end, x), int(nfev), int(steps), wall,
                         f"{rejected} rejected")


# -- rastflow runs --------------------------------------------------------------------------
def rastflow_run(model, t_end: float, backend: str, solver: str = "rk4", **settings
                 ) -> peers.PeerRun:
    """One ``rastflow.simulate``; F(t_end) is the last sample of ``cable.y`` logged at 1 Hz
    (or at 1/t_end for shorter runs)."""
    import rastflow

    start = time.perf_counter()
    result = rastflow.simulate(model, t_end=t_end, solver=solver, backend=backend,
                               log_rate=1.0 / min(1.0, t_end), log_signals=["cable.y"],
                               **settings)
    wall = time.perf_counter() - start
    stats = result.status.stats
    return peers.PeerRun(float(result["cable.y"][-1]), int(stats["rhs_evals"]),
                         int(stats["steps"]), wall)


def timed(run: Callable[[], peers.PeerRun], repeats: int) -> peers.PeerRun:
    """Best of ``repeats`` by the run's own wall time."""
    best = None
    for _ in range(repeats):
        out = run()
        if best is None or out.wall < best.wall:
            best = out
    return best


def profile_top(run: Callable[[], object], calls: int, top: int = 10) -> str:
    """rastflow's functions by cumulative time over ``calls`` calls of ``run`` (the
    ``top`` first, below the api/engine entry points)."""
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(calls):
        run()
    prof.disable()
    out = io.StringIO()
    stats = pstats.Stats(prof, stream=out).sort_stats("cumulative")
    stats.print_stats(r"rastflow[/\\](?!api\.py|engine\.py:1\d\d\(run\))", top)
    lines = [ln for ln in out.getvalue().splitlines() if ln.strip()]
    head = next((i for i, ln in enumerate(lines) if ln.lstrip().startswith("ncalls")), 0)
    return "\n".join("    " + ln.replace(ROOT + os.sep, "") for ln in lines[head:])


def overhead_split(model, backend: str, repeats: int) -> str:
    """Wall time of the per-run set-up steps that do not depend on t_end."""
    from rastflow.codegen.generate import generate
    from rastflow.engine.evaluator import Evaluator

    parts = [("generate(python)", lambda: generate(model, "python")),
             ("generate(numba)", lambda: generate(model, "numba")),
             (f"Evaluator({backend}) (both generates, cache look-ups)",
              lambda: Evaluator(model, 0, backend))]
    if backend == "python":
        parts.pop(1)
    shown = []
    for label, fn in parts:
        wall, _ = best_of(fn, max(repeats, 5))
        shown.append(f"{label} {wall * 1e3:.1f} ms")
    return "; ".join(shown)


# -- workers (fresh processes) -------------------------------------------------------------
def worker_compile() -> dict:
    """First and second runs of each compiled loop in this process (cache per env)."""
    t0 = time.perf_counter()
    import numba  # noqa: F401 - timed on its own

    t1 = time.perf_counter()
    import rastflow

    model = rastflow.load(DIAGRAM)
    t2 = time.perf_counter()
    out = {"import_numba_s": t1 - t0, "import_load_s": t2 - t1}
    runs = {
        "rk4": lambda: rastflow_run(model, 0.01, "numba", dt=DT),
        "dopri5": lambda: rastflow_run(model, 0.01, "numba", "dopri5", rtol=RTOL, atol=ATOL),
        "batch": lambda: rastflow.simulate_batch(
            model, {"k": [peers.STIFFNESS, peers.STIFFNESS]}, t_end=0.01, solver="rk4",
            dt=DT, log_rate=100.0, log_signals=["cable.y"], backend="numba"),
    }
    for name, run in runs.items():
        first, _ = best_of(run, 1)
        second, _ = best_of(run, 1)
        out[name] = [first, second]
    return out


def worker_python(t_end: float, t_short: float, repeats: int) -> dict:
    """rastflow's python backend and the pure-Python RK4, with ``import numba`` failing."""
    if "numba" in sys.modules:
        raise RuntimeError("numba was imported before it could be blocked")
    sys.modules["numba"] = None  # any `import numba` now raises ImportError
    import rastflow
    from rastflow.codegen.generate import generate
    from rastflow.codegen.jit import numba_available

    model = rastflow.load(DIAGRAM)
    rastflow_run(model, 0.01, "python", dt=DT)  # warm-up: code generation
    out: dict = {"numba_available": numba_available()}
    for key, horizon in (("rastflow", t_end), ("rastflow_short", t_short)):
        run = timed(lambda h=horizon: rastflow_run(model, h, "python", dt=DT), repeats)
        out[key] = run.__dict__
    out["rastflow_dopri5"] = timed(lambda: rastflow_run(
        model, t_end, "python", "dopri5", rtol=RTOL, atol=ATOL), repeats).__dict__
    out["overhead_s"] = timed(lambda: rastflow_run(model, 10 * DT, "python", dt=DT),
                              repeats).wall
    out["pure"] = timed(lambda: peers.rk4_pure(t_end, DT), repeats).__dict__
    out["pure_short"] = timed(lambda: peers.rk4_pure(t_short, DT), repeats).__dict__
    out.update(python_split(model, generate(model, "python"), t_end, repeats))
    out["numba_after"] = sys.modules.get("numba") is not None
    return out


def _exec_generated(source: str, kernels) -> dict:
    from rastflow.codegen.generate import _resolve

    namespace: dict = {"np": np}
    for name, module, qualname in kernels:
        namespace[name] = _resolve(module, qualname)
    exec(compile(source, "<generated>", "exec"), namespace)  # noqa: S102 - rastflow's code
    return namespace


def unroll_sums(source: str, sum_name: str) -> str:
    """``source`` with every call of the Sum kernel ``sum_name(g, u1, u2, ...)`` written
    out as ``(g[0] * u1 + g[1] * u2 + ...)`` (what codegen could emit)."""
    def expand(match):
        gains, *inputs = (a.strip() for a in match.group(1).split(","))
        return "(" + " + ".join(f"{gains}[{i}] * {u}" for i, u in enumerate(inputs)) + ")"

    return re.sub(rf"{sum_name}\(([^()]*)\)", expand, source)


def python_split(model, code, t_end: float, repeats: int) -> dict:
    """Where the python backend's RK4 time goes: the generated ``rk4_steps`` loop alone; one
    call of the generated scalar ``rhs_s``, of its kernels that are called rather than
    inlined, and of ``rk4_pure``'s right-hand side; and a what-if: the same source with the
    Sum calls unrolled into arithmetic over gains held as a tuple of floats."""
    namespace = _exec_generated(code.source, code.kernels)
    env = list(model.env_template)
    state = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
    n_steps, dt_ns = round(t_end / DT), round(DT * 1e9)
    x0 = np.zeros(model.n_states)
    per_call = {}
    rhs_s = namespace["rhs_s"]
    per_call["generated rhs_s"] = _per_call(lambda: rhs_s(0.3, *state, env))
    body = code.source.split("def rhs_s")[1].split("def rk4_steps")[0]
    for name, _module, _qualname in code.kernels:
        args = _sample_args(env, body, name)
        if args is not None:
            calls = body.count(f"{name}(")
            fn = namespace[name]
            per_call[f"  {name} x{calls}"] = _per_call(lambda f=fn, a=args: f(*a)) * calls
    hand = _pure_rhs()
    per_call["pure-Python rhs (rk4_pure)"] = _per_call(lambda: hand(0.3, *state))
    walls = {}
    loop = namespace["rk4_steps"]
    walls["generated rk4_steps alone"], _ = best_of(
        lambda: loop(x0, 0, dt_ns, n_steps, env), repeats)
    sums = [name for name, _m, qualname in code.kernels if qualname == "Sum.output"]
    if sums:
        unrolled = _exec_generated(unroll_sums(code.source, sums[0]), code.kernels)
        env_t = [tuple(float(v) for v in value) if isinstance(value, np.ndarray) else value
                 for value in env]
        rhs_u, loop_u = unrolled["rhs_s"], unrolled["rk4_steps"]
        per_call["what-if: rhs_s, sums unrolled, tuple gains"] = _per_call(
            lambda: rhs_u(0.3, *state, env_t))
        walls["what-if: rk4_steps, sums unrolled, tuple gains"], _ = best_of(
            lambda: loop_u(x0, 0, dt_ns, n_steps, env_t), repeats)
    assigned = re.findall(r"^    d?s[\d, ds]* = (.)", body, re.MULTILINE)
    return {"per_call_us": {k: v * 1e6 for k, v in per_call.items()}, "loop_walls": walls,
            "inlined_kernels": [assigned.count("("), len(assigned)]}


def _per_call(fn: Callable[[], object], calls: int = 20000, repeats: int = 3) -> float:
    """Best over ``repeats`` of the mean time of ``calls`` calls of ``fn``."""
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def _sample_args(env: list, body: str, name: str):
    """The arguments of the first call of kernel ``name`` in the generated ``body``, env
    slots read from ``env``, signals and time set to 0.5 (None if it is not called)."""
    at = body.find(f"{name}(")
    if at < 0:
        return None
    inner = body[at + len(name) + 1:body.find(")", at)]
    return [env[int(token[2:-1])] if token.startswith("e[") else 0.5
            for token in (s.strip() for s in inner.split(","))]


def _pure_rhs():
    """The local right-hand side of ``peers.rk4_pure`` (same code, reachable for timing)."""
    w2, c2 = peers.OMEGA_V * peers.OMEGA_V, 2.0 * peers.ZETA_V * peers.OMEGA_V
    sin = math.sin
    p = peers

    def rhs(t, y, yd, x, om, stretch, i):
        ld = p.RADIUS * om - p.V_AMPLITUDE * sin(p.V_OMEGA * t)
        f = p.STIFFNESS * stretch + p.CABLE_DAMPING * ld
        e = p.SETPOINT - f
        return (yd, w2 * (p.KP * e + p.KI * i - y) - c2 * yd, p.ACT_GAIN * y,
                (p.DRIVE_GAIN * x - f * p.RADIUS - p.DAMPING * om) / p.INERTIA, ld, e)

    return rhs


def run_worker(args: list[str], env: dict | None = None, timeout: float = 900) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout,
                          cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"worker {args} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


# -- the five targets ----------------------------------------------------------------------
def target_rk4(args, model, hand, ref: float, cold: dict | None, warm: dict | None) -> Target:
    from rastflow.engine.evaluator import Evaluator

    print("== 1. RK4 dt 1e-4, numba backend vs hand-written numba RK4 (target <= 3x) ==")
    t_end, reps = args.t_end, args.repeats
    start = time.perf_counter()
    hand_rk4(hand, 0.01, 100.0)
    hand_compile = time.perf_counter() - start
    rastflow_run(model, 0.01, "numba", dt=DT)  # warm-up (loads or compiles)
    ours = timed(lambda: rastflow_run(model, t_end, "numba", dt=DT), reps)
    overhead = timed(lambda: rastflow_run(model, 10 * DT, "numba", dt=DT), reps).wall
    wall_hand, log = best_of(lambda: hand_rk4(hand, t_end, 1.0), reps)
    f_hand = float(log[-1])
    ev = Evaluator(model, 0, "numba")
    n_steps = round(t_end / DT)
    x0 = np.zeros(model.n_states)
    dt_ns = round(DT * 1e9)
    loop, _ = best_of(lambda: ev.jit.rk4_steps(x0, 0, dt_ns, n_steps, ev.p, ev.d), reps)
    ratio = ours.wall / wall_hand
    ok_f = agrees(ours.tension, ref) and agrees(f_hand, ref)
    rows = [("rastflow simulate rk4 [numba]", ours.wall, ours.rhs_evals, ours.tension),
            ("  split: per-run overhead (a 10-step run)", overhead, None, None),
            ("  split: the compiled loop alone (rk4_steps)", loop, 4 * n_steps, None),
            ("hand-written numba RK4", wall_hand, 4 * n_steps, f_hand)]
    print(f"{'run':<48} {'wall s':>9} {'RHS evals':>10} {'ns/eval':>8} {'F(t_end) N':>14}")
    for label, wall, evals, tension in rows:
        per = f"{wall / evals * 1e9:8.1f}" if evals else f"{'':8}"
        f_txt = f"{tension:14.6f}" if tension is not None else ""
        print(f"{label:<48} {wall:>9.4f} {evals or '':>10} {per} {f_txt}")
    print(f"reference F({t_end:g} s) = {ref:.6f} N; both agree to 5 digits: "
          f"{'yes' if ok_f else 'NO'}")
    print(f"compile: hand-written first call {hand_compile:.2f} s (njit, no cache)")
    if cold is not None:
        for label, data in (("rastflow, cold cache (fresh process, empty cache)", cold),
                            ("rastflow, warm cache (fresh process)", warm)):
            parts = ", ".join(f"{k} {v[0] - v[1]:.2f} s" for k, v in data.items()
                              if isinstance(v, list))
            print(f"  {label}: first run minus second run: {parts}; import numba "
                  f"{data['import_numba_s']:.2f} s, import rastflow + load "
                  f"{data['import_load_s']:.2f} s")
    ok = ratio <= 3.0 and (ok_f or args.quick)
    print(f"ratio rastflow / hand-written = {ratio:.2f} (loop alone {loop / wall_hand:.2f}, "
          f"overhead {overhead / ours.wall:.0%} of the run) -> {verdict(ok)}")
    print(f"  per-run overhead split: {overhead_split(model, 'numba', reps)}")
    if ratio > 3.0 or args.profile:
        print("  per-run overhead profile (20 runs of 10 steps, cumulative):")
        print(profile_top(lambda: rastflow_run(model, 10 * DT, "numba", dt=DT), 20))
    print()
    return Target("RK4 numba <= 3x hand numba", ok, f"{ratio:.2f}x ({ours.wall * 1e3:.1f} ms "
                  f"vs {wall_hand * 1e3:.1f} ms)")


def target_dopri5(args, model, hand, ref: float) -> Target:
    print("== 2. Dopri5 rtol 1e-6, numba backend vs hand-written numba Dopri5 "
          "(target <= 3x) ==")
    t_end, reps = args.t_end, args.repeats

    def ours_at(rtol):
        return timed(lambda: rastflow_run(model, t_end, "numba", "dopri5", rtol=rtol,
                                          atol=ATOL), reps)

    def hand_at(rtol):
        return timed(lambda: hand_dopri5(hand, t_end, rtol), reps)

    hand_dopri5(hand, 0.01, RTOL)  # compile
    rastflow_run(model, 0.01, "numba", "dopri5", rtol=RTOL, atol=ATOL)
    ours, theirs = ours_at(RTOL), hand_at(RTOL)
    overhead = timed(lambda: rastflow_run(model, 10 * DT, "numba", "dopri5", rtol=RTOL,
                                          atol=ATOL), reps).wall
    loop, loop_out = best_of(dopri5_loop_only(model, t_end), reps)
    print(f"{'run':<40} {'wall s':>9} {'steps':>7} {'RHS evals':>10} {'ns/eval':>8} "
          f"{'F(t_end) N':>14} {'|error| N':>9}")
    for label, run in (("rastflow simulate dopri5 [numba]", ours),
                       ("hand-written numba Dopri5", theirs)):
        print(f"{label:<40} {run.wall:>9.4f} {run.steps:>7} {run.rhs_evals:>10} "
              f"{run.wall / run.rhs_evals * 1e9:>8.1f} {run.tension:>14.6f} "
              f"{abs(run.tension - ref):>9.1e} {run.note}")
    print(f"{'  rastflow per-run overhead (10 steps)':<40} {overhead:>9.4f}")
    print(f"{'  rastflow dopri5_segment alone, 0..t_end':<40} {loop:>9.4f} {loop_out[0]:>7} "
          f"{loop_out[1]:>10} {loop / loop_out[1] * 1e9:>8.1f}")
    ratio = ours.wall / theirs.wall
    step_ratio = ours.steps / theirs.steps
    print(f"ratio at rtol 1e-6: {ratio:.2f} (steps {step_ratio:.3f}x, RHS evals "
          f"{ours.rhs_evals / theirs.rhs_evals:.3f}x)")
    # equal achieved accuracy: wall time of each at rastflow's error at rtol 1e-6, needed
    # only when the two take different steps (different work for a different error)
    eq_ratio = ratio
    if abs(step_ratio - 1.0) > 0.1 or args.sweep:
        target = abs(ours.tension - ref)
        print(f"equal accuracy: wall at |error| = {target:.1e} N, interpolated log-log over "
              f"an rtol sweep {SWEEP_RTOLS[0]:.0e}..{SWEEP_RTOLS[-1]:.0e}:")
        walls = {}
        for name, at in (("rastflow", ours_at), ("hand", hand_at)):
            points = [(r, run, abs(run.tension - ref)) for r in SWEEP_RTOLS for run in (at(r),)]
            walls[name] = interpolate_wall(points, target)
            trail = " ".join(f"{r:.0e}:{err:.1e}" for r, _run, err in points)
            shown = f"{walls[name]:.4f} s" if walls[name] else "not reached"
            print(f"  {name:<9} {shown:>12}   (rtol:|error| {trail})")
        if walls["rastflow"] and walls["hand"]:
            eq_ratio = walls["rastflow"] / walls["hand"]
    else:
        print("the two take the same steps (within 10%) to the same error: equal rtol is equal "
              "work and equal accuracy here, no sweep needed (--sweep runs one)")
    ok = ratio <= 3.0 and eq_ratio <= 3.0 and (agrees(ours.tension, ref) or args.quick)
    print(f"ratio rastflow / hand-written = {ratio:.2f} at rtol 1e-6, {eq_ratio:.2f} at equal "
          f"accuracy (overhead {overhead / ours.wall:.0%} of the run) -> {verdict(ok)}")
    print(f"  loop alone / hand-written = {loop / theirs.wall:.2f}")
    if ratio > 3.0 or args.profile:
        print("  per-run overhead profile (20 runs of 1 ms, cumulative):")
        print(profile_top(lambda: rastflow_run(model, 10 * DT, "numba", "dopri5", rtol=RTOL,
                                               atol=ATOL), 20))
    print()
    return Target("Dopri5 numba <= 3x hand numba", ok,
                  f"{ratio:.2f}x at rtol 1e-6 ({ours.wall * 1e3:.1f} ms vs "
                  f"{theirs.wall * 1e3:.1f} ms), {eq_ratio:.2f}x at equal accuracy")


def dopri5_loop_only(model, t_end: float) -> Callable[[], tuple[int, int]]:
    """A call of rastflow's compiled ``dopri5_segment`` over [0, t_end] from the zero state
    with the initial step rastflow's driver uses; it returns (steps, RHS evaluations)."""
    from rastflow.codegen import segments
    from rastflow.engine.compiled_variable import initial_step as _initial_step
    from rastflow.engine.evaluator import Evaluator
    from rastflow.solvers import SolverStats

    ev = Evaluator(model, 0, "numba")
    fa = ev.jit.addresses(False, False, False)
    x0 = np.zeros(model.n_states)
    atol = np.full(model.n_states, ATOL)
    h0 = _initial_step(ev.rhs, 0.0, x0, RTOL, atol, SolverStats(), 5)
    cols = np.zeros(0, dtype=np.int64)
    y = np.empty(len(ev.jit.layout.signal_slots))
    ybuf, tbuf = np.empty((1, 0)), np.empty(1, dtype=np.int64)
    g, dirs = np.zeros(0), np.zeros(0, dtype=np.int64)
    # no sample hits: empty rate arrays
    no_rates = np.zeros(0, dtype=np.int64)
    no_blocks = np.zeros((0, len(model.blocks)), dtype=np.bool_)
    no_mask = np.zeros(len(model.blocks), dtype=np.bool_)

    def run() -> tuple[int, int]:
        # no log columns, no event functions, no rates, no noise: the bare integration loop
        out = segments.dopri5_segment(
            fa, x0, 0.0, t_end, h0, RTOL, atol, 0.0, 1e300, ev.p, ev.d,
            np.zeros(model.n_states), False, 1e-4, 10_000_000, 0, 0, round(t_end * 1e9), cols,
            y, ybuf, tbuf, g, dirs, np.zeros(0, dtype=np.bool_), no_rates, no_rates,
            no_blocks, no_mask, False, np.zeros(1, dtype=np.int64), np.zeros((1, 1)),
            np.zeros(3, dtype=np.int64), 1, no_rates, no_rates, np.zeros(1, dtype=np.int64),
            np.zeros((1, 1)), no_rates, 0)
        return int(out[5]), int(out[7]) + 2

    return run


def interpolate_wall(points, target: float) -> float | None:
    """Wall time at ``target`` error, log-log between the last sweep point above it and the
    first from which on every point meets it (None if never met)."""
    first = None
    for i in range(len(points) - 1, -1, -1):
        if points[i][2] <= target:
            first = i
        else:
            break
    if first is None:
        return None
    run, err = points[first][1], points[first][2]
    if first == 0:
        return run.wall
    run0, err0 = points[first - 1][1], points[first - 1][2]
    lo, hi = math.log(max(err, 1e-300)), math.log(err0)
    frac = (math.log(target) - hi) / (lo - hi) if lo != hi else 1.0
    return math.exp(math.log(run0.wall) + frac * (math.log(run.wall) - math.log(run0.wall)))


def target_python(args, ref: float, ref_short: float) -> Target:
    print("== 3. Python backend (numba blocked), RK4 dt 1e-4: >= 20x faster than bdsim and "
          "PathSim, <= 2x the hand-written pure-Python RK4 ==")
    t_end, t_short, reps = args.t_end, args.pathsim_t_end, args.repeats
    data = run_worker(["python", str(t_end), str(t_short), str(reps)])
    if data["numba_available"] or data["numba_after"]:
        raise RuntimeError("the python-backend worker could import numba")
    print("(in a subprocess where `import numba` raises ImportError: rastflow.codegen.jit."
          "numba_available() was False and numba was never loaded)")
    ours = peers.PeerRun(**data["rastflow"])
    ours_short = peers.PeerRun(**data["rastflow_short"])
    pure = peers.PeerRun(**data["pure"])
    dopri = peers.PeerRun(**data["rastflow_dopri5"])
    rows = [(f"rastflow rk4 [python], {t_end:g} s", ours, ref),
            (f"pure-Python RK4 (peers.rk4_pure), {t_end:g} s", pure, ref),
            (f"rastflow dopri5 rtol 1e-6 [python], {t_end:g} s", dopri, ref),
            (f"rastflow rk4 [python], {t_short:g} s", ours_short, ref_short)]
    peer_rows = []
    if not args.no_peers:
        for label, run, horizon, ref_h, base in (
                (f"bdsim RK45 rtol 1e-6 (no fixed step), {t_end:g} s",
                 lambda: peers.run_bdsim(t_end, RTOL, ATOL), t_end, ref, ours),
                (f"PathSim RK4 dt 1e-4, {t_short:g} s",
                 lambda: peers.run_pathsim(t_short, DT), t_short, ref_short, ours_short)):
            try:
                peer = timed(run, reps if horizon == t_end else max(1, reps - 1))
            except peers.PeerUnavailable as exc:
                print(f"{label}: skipped ({exc})")
                peer_rows.append((label, None, base))
                continue
            rows.append((label, peer, ref_h))
            peer_rows.append((label, peer, base))
    print(f"{'run':<48} {'wall s':>9} {'RHS evals':>10} {'us/eval':>8} {'F(t_end) N':>14} "
          f"{'|error| N':>9}")
    agree = True
    for label, run, ref_h in rows:
        print(f"{label:<48} {run.wall:>9.3f} {run.rhs_evals:>10} "
              f"{run.wall / run.rhs_evals * 1e6:>8.2f} {run.tension:>14.6f} "
              f"{abs(run.tension - ref_h):>9.1e} {run.note}")
        agree = agree and agrees(run.tension, ref_h)
    print(f"{'  rastflow per-run overhead (10 steps)':<48} {data['overhead_s']:>9.3f}")
    pure_ratio = ours.wall / pure.wall
    ok_pure = pure_ratio <= 2.0
    print(f"rastflow [python] / pure-Python RK4 = {pure_ratio:.2f} (target <= 2) -> "
          f"{verdict(ok_pure)}")
    ok = ok_pure
    parts = [f"{pure_ratio:.2f}x the pure-Python RK4"]
    for label, peer, base in peer_rows:
        name = label.split()[0]
        if peer is None:
            print(f"{name}: skipped, no verdict")
            continue
        speedup = peer.wall / base.wall
        per_eval = (peer.wall / peer.rhs_evals) / (base.wall / base.rhs_evals)
        print(f"{name} / rastflow rk4 [python] = {speedup:.1f} on wall, {per_eval:.1f} per RHS "
              f"evaluation (target >= 20 on wall) -> {verdict(speedup >= 20.0)}")
        if name == "bdsim":
            print(f"  same method (Dormand-Prince 5(4), rtol 1e-6): bdsim / rastflow dopri5 "
                  f"[python] = {peer.wall / dopri.wall:.1f} on wall (information; bdsim cannot "
                  f"run RK4 at a fixed step)")
        ok = ok and speedup >= 20.0
        parts.append(f"{speedup:.1f}x faster than {name}")
    print("where one RHS evaluation's time goes (us per call, best of 3 x 20000 calls):")
    for name, us in data["per_call_us"].items():
        print(f"  {name:<46} {us:>7.3f}")
    print(f"the RK4 loop without simulate() around it, {t_end:g} s (rastflow's run: "
          f"{ours.wall:.3f} s; pure-Python RK4 {pure.wall:.3f} s):")
    for name, wall in data["loop_walls"].items():
        print(f"  {name:<46} {wall:>7.3f} s = {wall / pure.wall:.2f}x the pure-Python RK4")
    inlined, kernels = data["inlined_kernels"]
    print(f"  ({inlined} of the {kernels} kernel calls in the generated rhs_s are inlined as "
          f"arithmetic; the others are Python calls)")
    print()
    ok = ok and (agree or args.quick)
    return Target("Python backend: >= 20x peers, <= 2x pure Python", ok, "; ".join(parts))


def target_batch(args, model, hand) -> Target:
    import rastflow

    print(f"== 4. {N_VARIANTS} variants, cable stiffness 0.8x..1.2x: simulate_batch [numba] "
          f"vs hand-written numba RK4 x {N_VARIANTS} sequential (target <= 2x) ==")
    t_end, reps = args.t_end, args.repeats
    k_values = np.linspace(0.8, 1.2, N_VARIANTS) * peers.STIFFNESS

    def batch(horizon=t_end, values=k_values):
        return rastflow.simulate_batch(model, {"k": list(values)}, t_end=horizon,
                                       solver="rk4", dt=DT, log_rate=100.0,
                                       log_signals=["cable.y"], backend="numba")

    def sequential():
        return np.stack([hand_rk4(hand, t_end, 100.0, k) for k in k_values])

    hand_rk4(hand, 0.01, 100.0, k_values[0])  # compile the hand-written loop, untimed
    start = time.perf_counter()
    batch(0.01, k_values[:2])
    first = time.perf_counter() - start
    wall_batch, result = best_of(batch, reps)
    wall_seq, logs = best_of(sequential, reps)
    overhead, _ = best_of(lambda: batch(10 * DT), reps)
    import numba

    final = result["cable.y"][:, -1]
    diff = float(np.max(np.abs(final - logs[:, -1]) / np.abs(logs[:, -1])))
    ratio = wall_batch / wall_seq
    print(f"{'run':<52} {'wall s':>9} {'ms/variant':>11}")
    for label, wall in ((f"rastflow simulate_batch ({result.mode}, "
                         f"{numba.get_num_threads()} thread(s))", wall_batch),
                        ("  split: per-call overhead (a 10-step batch)", overhead),
                        ("hand-written numba RK4, 100 sequential calls", wall_seq)):
        print(f"{label:<52} {wall:>9.3f} {wall / N_VARIANTS * 1e3:>11.2f}")
    print(f"first simulate_batch call in this process (loads or compiles batch_run): "
          f"{first:.2f} s")
    print(f"F(t_end) of the variants: {final.min():.3f} .. {final.max():.3f} N; largest "
          f"relative difference batch vs hand-written {diff:.1e}")
    ok = ratio <= 2.0 and diff <= AGREE_REL
    print(f"ratio batch / sequential hand-written = {ratio:.2f} -> {verdict(ok)}")
    print()
    return Target("batch of 100 <= 2x hand numba x 100", ok,
                  f"{ratio:.2f}x ({wall_batch:.3f} s vs {wall_seq:.3f} s)")


def chain_run(model, backend: str, n_steps: int, dt: float = 1e-4) -> int:
    """A fixed-step RK4 run of ``n_steps`` logging one signal at two ticks; its RHS
    evaluations."""
    import rastflow

    result = rastflow.simulate(model, t_end=n_steps * dt, dt=dt, solver="rk4",
                               backend=backend, log_rate=1 / (n_steps * dt),
                               log_signals=["i0.y"])
    return result.status.stats["rhs_evals"]


def target_chains(args) -> Target:
    import rastflow
    from rastflow.engine.evaluator import Evaluator

    sizes = sorted(set(args.chain_sizes) | set(args.numba_chain_sizes))
    print(f"== 5. engine overhead per block per evaluation, chains of N integrators fed by a "
          f"constant (N = {', '.join(map(str, sizes))}) ==")
    reps = args.repeats
    columns = ("interpreted", "python", "numba via Evaluator", "numba in RK4 loop")
    per_eval: dict[str, dict[int, float]] = {c: {} for c in columns}
    setup_rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            path = os.path.join(tmp, f"chain{n}.yaml")
            with open(path, "w") as fh:
                fh.write(chain_yaml(n))
            model = rastflow.load(path)
            x = np.zeros(model.n_states) + 0.5
            backends = ["interpreted", "python"] if n in args.chain_sizes else []
            if n in args.numba_chain_sizes:
                backends.append("numba")
            setup = {}
            for backend in backends:
                start = time.perf_counter()
                ev = Evaluator(model, 0, backend)
                ev.rhs(0.0, x)
                setup[backend] = time.perf_counter() - start
                calls = max(50, 300_000 // n) if backend != "numba" else 20_000
                key = "numba via Evaluator" if backend == "numba" else backend
                _per_call(lambda e=ev, v=x: e.rhs(0.1, v), calls, 1)  # settle, untimed
                per_eval[key][n] = _per_call(lambda e=ev, v=x: e.rhs(0.1, v), calls,
                                             max(reps, 5))
            overhead = {}
            for backend in (b for b in backends if b != "interpreted"):
                # the compiled (or generated) RK4 loop: a long run minus a 10-step run
                start = time.perf_counter()
                chain_run(model, backend, 10)
                setup[f"{backend} loop"] = time.perf_counter() - start
                short_wall, short_evals = best_of(
                    lambda m=model, b=backend: chain_run(m, b, 10), reps)
                overhead[backend] = short_wall
                if backend == "numba":
                    steps = max(2000, 20_000_000 // n)
                    long_wall, long_evals = best_of(
                        lambda m=model, s=steps: chain_run(m, "numba", s), reps)
                    per_eval["numba in RK4 loop"][n] = ((long_wall - short_wall)
                                                        / (long_evals - short_evals))
            setup_rows.append((n, setup, overhead))
    print(f"{'us per RHS evaluation':<22} " + " ".join(f"{f'N={n}':>10}" for n in sizes)
          + f" {'a us':>8} {'b ns/block':>11} {'R^2':>8} {'max resid':>9}")
    fits = {}
    for col in columns:
        ns = np.array(sorted(per_eval[col]), dtype=float)
        times = np.array([per_eval[col][int(n)] for n in ns])
        cells = " ".join(f"{per_eval[col][n] * 1e6:>10.4f}" if n in per_eval[col] else
                         f"{'-':>10}" for n in sizes)
        if len(ns) < 2:
            print(f"{col:<22} {cells}")
            continue
        # relative least squares (weights 1/t): every N counts alike, not just the largest
        b, a = np.polyfit(ns, times, 1, w=1.0 / times)
        pred = a + b * ns
        ss_res = float(np.sum((times - pred) ** 2))
        ss_tot = float(np.sum((times - times.mean()) ** 2))
        r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0
        resid = float(np.max(np.abs(times - pred) / times))
        fits[col] = (a, b, r2, resid)
        print(f"{col:<22} {cells} {a * 1e6:>8.3f} {b * 1e9:>11.2f} {r2:>8.5f} {resid:>9.1%}")
    print(f"{'ns per block (t / N)':<22}")
    for col in columns:
        cells = " ".join(f"{per_eval[col][n] / n * 1e9:>10.2f}" if n in per_eval[col] else
                         f"{'-':>10}" for n in sizes)
        print(f"  {col:<20} {cells}")
    print("fit: time per RHS evaluation = a + b N, least squares on relative error; b = cost per "
          "block per evaluation; max resid = largest |measured - fit| / measured")
    print(f"{'set-up and per-run cost':<22} {'N':>5} {'Evaluator s (interp/python/numba)':>36} "
          f"{'first 10-step run s (python/numba)':>36} {'10-step run ms':>18}")
    for n, setup, overhead in setup_rows:
        ev_txt = "/".join(f"{setup[b]:.2f}" if b in setup else "-"
                          for b in ("interpreted", "python", "numba"))
        loop_txt = "/".join(f"{setup[f'{b} loop']:.2f}" if f"{b} loop" in setup else "-"
                            for b in ("python", "numba"))
        run_txt = "/".join(f"{overhead[b] * 1e3:.1f}" if b in overhead else "-"
                           for b in ("python", "numba"))
        print(f"{'':<22} {n:>5} {ev_txt:>36} {loop_txt:>36} {run_txt:>18}")
    if 1000 not in args.numba_chain_sizes:
        print("  (numba rows leave out N = 1000 by default: its unrolled RK4 loop takes about "
              "9 minutes to compile the first time; --numba-chain-sizes 10,100,1000 adds it, "
              "cached after that)")
    linear = all(resid <= 0.25 for _a, _b, _r2, resid in fits.values())
    print(f"linear in N (every fit within 25% of every point): {'yes' if linear else 'NO'} "
          f"-> {verdict(linear)}")
    print()
    summary = ", ".join(f"{col} {fits[col][1] * 1e9:.3g} ns/block (R^2 {fits[col][2]:.4f})"
                        for col in columns if col in fits)
    return Target("per-block cost linear in N", linear, summary)


# -- main ----------------------------------------------------------------------------------
def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help="2 s of simulated time, one repeat, chains N = 10, 100; no F checks")
    ap.add_argument("--no-peers", action="store_true", help="skip bdsim and PathSim")
    ap.add_argument("--no-cold", action="store_true",
                    help="skip the cold-/warm-cache compile measurement (two subprocesses)")
    ap.add_argument("--profile", action="store_true",
                    help="print the per-run overhead profiles even when targets pass")
    ap.add_argument("--sweep", action="store_true",
                    help="always run the Dopri5 equal-accuracy rtol sweep")
    ap.add_argument("--repeats", type=int, default=None, help="timing repeats (best of)")
    ap.add_argument("--pathsim-t-end", type=float, default=None,
                    help="horizon of the PathSim comparison in s (default 2; quick 0.2)")
    ap.add_argument("--chain-sizes", default=None,
                    help="chain lengths N for the interpreted and python backends "
                         "(default 10,100,1000; quick 10,100)")
    ap.add_argument("--numba-chain-sizes", default=None,
                    help="chain lengths N for the numba backend (default 10,100,300; quick "
                         "10,100): a cold compile of N = 1000 takes minutes")
    ap.add_argument("--only", default=None,
                    help="run only these targets (comma-separated numbers 1-5)")
    ap.add_argument("--worker", nargs="*", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker is not None:
        kind, *rest = args.worker
        out = (worker_compile() if kind == "compile" else
               worker_python(float(rest[0]), float(rest[1]), int(rest[2])))
        print(json.dumps(out))
        return 0
    args.t_end = 2.0 if args.quick else 20.0
    args.repeats = args.repeats or (1 if args.quick else 3)
    args.pathsim_t_end = args.pathsim_t_end or (0.2 if args.quick else 2.0)
    args.chain_sizes = [int(v) for v in (args.chain_sizes or (
        "10,100" if args.quick else "10,100,1000")).split(",")]
    args.numba_chain_sizes = [int(v) for v in (args.numba_chain_sizes or (
        "10,100" if args.quick else "10,100,300")).split(",")]
    start = time.perf_counter()
    print(versions())
    import numba

    import rastflow

    print(f"numba threads {numba.get_num_threads()}, {os.cpu_count()} CPUs; best of "
          f"{args.repeats} per timing; t_end {args.t_end:g} s")
    ref = peers.WINCH_F20 if args.t_end == 20.0 else peers.winch_reference(args.t_end)
    ref_short = peers.winch_reference(args.pathsim_t_end)
    only = {int(v) for v in args.only.split(",")} if args.only else {1, 2, 3, 4, 5}
    cold = warm = None
    if not args.no_cold and 1 in only:
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, RASTFLOW_CACHE=cache,
                       NUMBA_CACHE_DIR=os.path.join(cache, "numba"))
            cold = run_worker(["compile"], env)
            warm = run_worker(["compile"], env)
    model = rastflow.load(DIAGRAM)
    hand = build_hand_numba()
    print()
    runs = {1: lambda: target_rk4(args, model, hand, ref, cold, warm),
            2: lambda: target_dopri5(args, model, hand, ref),
            3: lambda: target_python(args, ref, ref_short),
            4: lambda: target_batch(args, model, hand),
            5: lambda: target_chains(args)}
    targets = [run() for number, run in runs.items() if number in only]
    print("== summary ==")
    for tg in targets:
        print(f"{verdict(tg.ok)}  {tg.name}: {tg.summary}")
    if args.quick:
        print("(--quick: 2 s runs, so rastflow's per-run overhead weighs ten times more than "
              "in a full run; the verdicts are the full run's to give)")
    else:
        print("(a full run: F(20 s) checked against 1398.995 N wherever a target says so)")
    print(f"total {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
