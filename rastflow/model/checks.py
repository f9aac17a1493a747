"""Checks on a laid-out or compiled model, and the wiring-derived Jacobian pattern.

``_to_ns`` turns sample periods/offsets into whole nanoseconds (used by the layout);
``_check_log_signals`` checks ``simulation.log.signals`` against the built model (last step
of compilation); ``check_fixed_step`` is the run-time check that sample periods, offsets and
the log period sit on a fixed-step solver's grid; ``state_sparsity`` derives the
d(dx/dt)/dx sparsity pattern from the port graph for implicit solvers.
"""

from __future__ import annotations

import difflib
import math

import numpy as np

from rastflow.errors import CompileError, Location
from rastflow.model.compiled import CompiledModel


def _check_log_signals(model: CompiledModel) -> None:
    sim = model.simulation
    locs = model.spec.simulation_locs
    for setting in ("log_signals", "log_fast"):
        wanted = sim.get(setting)
        if not wanted:
            continue
        names = {s.name for s in model.signals}
        blocks = {b.path for b in model.blocks}
        loc = locs.get(setting, Location(model.path))
        from rastflow.recording.result import normalize_signal_name

        what = setting.replace("_", ".", 1)
        for raw in wanted:
            key = normalize_signal_name(model.aliases.get(raw, raw))
            if key not in names and key not in blocks:
                near = difflib.get_close_matches(key, sorted(names | blocks), n=1)
                hint = f"; did you mean `{near[0]}`?" if near else ""
                raise CompileError(f"simulation.{what} names `{raw}`, which is neither a "
                                   f"block nor an output port{hint}", loc, key=what)
    slow = sim.get("log_slow_rate")
    if slow is not None:
        loc = locs.get("log_slow_rate", Location(model.path))
        rate = sim.get("log_rate")
        if rate is None:
            raise CompileError("simulation.log.slow_rate needs simulation.log.rate (the fast "
                               "rate it divides)", loc, key="log.slow_rate")
        if not sim.get("log_fast"):
            raise CompileError("simulation.log.slow_rate needs simulation.log.fast: the "
                               "signals kept at log.rate (the others are written at "
                               "slow_rate)", loc, key="log.slow_rate")
        ratio = rate / slow
        if round(ratio) < 1 or not math.isclose(ratio, round(ratio), rel_tol=1e-9):
            raise CompileError(f"simulation.log.slow_rate ({slow:g} Hz) must divide "
                               f"simulation.log.rate ({rate:g} Hz) a whole number of times",
                               loc, key="log.slow_rate")


def _to_ns(seconds: float, what: str, loc: Location, allow_zero: bool = False) -> int:
    ns = round(seconds * 1e9)
    if not math.isclose(ns / 1e9, seconds, rel_tol=1e-9, abs_tol=1e-15):
        raise CompileError(f"{what} ({seconds!r} s) is not a whole number of nanoseconds",
                           loc)
    if ns < 0 or (ns == 0 and not allow_zero):
        raise CompileError(f"{what} must be positive", loc)
    return ns


def check_fixed_step(model: CompiledModel, dt_ns: int, log_period_ns: int) -> None:
    """Fixed-step runs need every sample period, offset and the log period on the dt grid."""
    for blk in model.blocks:
        if blk.period_ns is None:
            continue
        if blk.period_ns % dt_ns or blk.offset_ns % dt_ns:
            raise CompileError(
                f"block `{blk.path}` samples every {blk.period_ns / 1e6:g} ms (offset "
                f"{blk.offset_ns / 1e6:g} ms), which is not an integer multiple of the fixed "
                f"step dt = {dt_ns / 1e6:g} ms; choose a dt that divides it or a "
                f"variable-step solver", blk.loc)
    if log_period_ns % dt_ns:
        raise CompileError(
            f"the log period {log_period_ns / 1e6:g} ms is not an integer multiple of the "
            f"fixed step dt = {dt_ns / 1e6:g} ms; choose simulation.log.rate so that "
            f"1/rate is a multiple of dt", model.spec.simulation_locs.get(
                "log_rate", Location(model.path)))


def state_sparsity(model: CompiledModel) -> np.ndarray:
    """Boolean (n, n) pattern of d(dx_i/dt)/dx_j from the wiring alone.

    Blocks couple only through wires: a state of block S can reach the derivative of block D
    only if a path of wires and (continuous) direct feedthroughs leads from S's outputs to
    D's inputs. Discrete blocks hold their outputs during a step and so cut such paths. Within
    a block the pattern is dense (conservative).
    """
    n = model.n_states
    pattern = np.zeros((n, n), dtype=bool)
    graph = model.ports
    discrete = {b.path for b in model.blocks if b.discrete}
    ranges = {b.path: b.x_slice for b in model.blocks if b.x_slice[1] > b.x_slice[0]}
    for src, (a0, a1) in ranges.items():
        pattern[a0:a1, a0:a1] = True
        seen: set = set()
        stack = [("out", src, p.name) for p in model.block(src).block.outputs]
        while stack:
            node = stack.pop()
            if node in seen:
                continue
            seen.add(node)
            for nxt in graph.successors(node):
                if nxt[0] == "in" and nxt[1] in ranges:
                    d0, d1 = ranges[nxt[1]]
                    pattern[d0:d1, a0:a1] = True
                if nxt[0] == "out" and nxt[1] in discrete:
                    continue
                stack.append(nxt)
    return pattern
