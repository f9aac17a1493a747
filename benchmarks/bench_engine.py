"""Engine overhead per block per evaluation, and logging's share of a run's wall time.

Run:  python benchmarks/bench_engine.py [--quick]

Prints, measured side by side in one run:
* the cost of one right-hand-side evaluation of a chain of N integrators (a constant driving
  N integrators in series), divided by the number of blocks, for N = 10, 100 (and 1000);
* a full RK4 run of the winch-servo model (its own 20 s at dt 1e-4, as issue 14 measured
  it; 5 s with --quick) with one signal at 10 Hz to memory vs every signal to an MCAP file
  at the diagram's default log rate and at 1 kHz: logging's share of the wall time, the
  file's size and the messages written per second of wall time.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

import rastflow
from rastflow.engine.evaluator import Evaluator

HERE = os.path.dirname(os.path.abspath(__file__))
REPEATS = 7
#: repeats of the compiled runs (tens of ms each: more of them, for a steadier best)
REPEATS_COMPILED = 21
ROOT = os.path.dirname(HERE)


def chain_yaml(n: int) -> str:
    lines = ["version: 1", f"name: chain{n}", "blocks:",
             "  - {id: src, type: constant, params: {value: 1.0}}"]
    lines += [f"  - {{id: i{i}, type: integrator}}" for i in range(n)]
    lines.append("connections:")
    lines.append("  - {from: src.y, to: i0.u}")
    lines += [f"  - {{from: i{i}.y, to: i{i + 1}.u}}" for i in range(n - 1)]
    lines.append("simulation: {t_end: 1, dt: 1e-3, solver: rk4}")
    return "\n".join(lines) + "\n"


def load_chain(n: int, tmp: str):
    path = os.path.join(tmp, f"chain{n}.yaml")
    with open(path, "w") as fh:
        fh.write(chain_yaml(n))
    return rastflow.load(path)


def time_rhs(model, repeats: int) -> float:
    ev = Evaluator(model, seed=0)
    x = np.array(model.x0, dtype=float) + 0.5
    ev.rhs(0.0, x)
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeats):
            ev.rhs(0.1, x)
        best = min(best, (time.perf_counter() - t0) / repeats)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer repeats, skip N=1000")
    args = ap.parse_args()
    sizes = (10, 100) if args.quick else (10, 100, 1000)
    print("== engine overhead: one RHS evaluation of a chain of N integrators ==")
    print(f"{'N blocks':>9} {'us / eval':>11} {'us / block / eval':>19}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            model = load_chain(n, tmp)
            per = time_rhs(model, repeats=max(20, 20000 // n))
            n_blocks = len(model.blocks)
            print(f"{n_blocks:>9} {per * 1e6:>11.2f} {per * 1e6 / n_blocks:>19.3f}")
    print("(peers bdsim and PathSim measure 4.5-7 us per block per evaluation)")
    print()
    print("== logging share of wall time: winch-servo model, RK4 ==")
    model = rastflow.load(os.path.join(ROOT, "diagrams", "benchmarks", "winch_servo.yaml"))
    t_end = 5.0 if args.quick else float(model.simulation["t_end"])
    from rastflow.codegen.jit import numba_available
    from rastflow.recording.mcap_recorder import McapRecorder

    print(f"(MCAP writer: {McapRecorder('x.mcap').writer}; t_end {t_end:g} s; best of "
          f"{REPEATS} (python) or {REPEATS_COMPILED} (numba) after a warm-up run, the three "
          f"configurations taken in turn, so a slow spell of the machine hits each alike)")
    print(f"{'backend':<8} {'configuration':<34} {'wall s':>8} {'messages':>9} {'share':>7} "
          f"{'file MB':>8} {'msg/s':>9}")
    for backend in ("python", "numba") if numba_available() else ("python",):
        rows = []
        with tempfile.TemporaryDirectory() as tmp:
            rastflow.simulate(model, t_end=0.01, backend=backend)  # compile / load code
            default = model.simulation["log_rate"]       # the diagram's own
            configs = (("memory only, 1 signal @10 Hz", 10.0, None),
                       (f"MCAP, all signals @{default:g} Hz (default)", None, "run-default.mcap"),
                       ("MCAP, all signals @1 kHz", 1000.0, "run-1khz.mcap"))
            best = [float("inf")] * len(configs)
            counts = [0] * len(configs)
            for _ in range(REPEATS if backend == "python" else REPEATS_COMPILED):
                for k, (_label, rate, out) in enumerate(configs):
                    t0 = time.perf_counter()
                    r = rastflow.simulate(model, t_end=t_end, log_rate=rate, backend=backend,
                                          log_signals=["cable.y"] if out is None else None,
                                          out=os.path.join(tmp, out) if out else None)
                    best[k] = min(best[k], time.perf_counter() - t0)
                    counts[k] = len(r.t) * len(r.channels)
            for k, (label, _rate, out) in enumerate(configs):
                size = os.path.getsize(os.path.join(tmp, out)) / 1e6 if out else 0.0
                rows.append((label, best[k], counts[k], size))
        base = rows[0][1]
        for label, wall, msgs, size in rows:
            share = max(0.0, (wall - base) / wall)
            print(f"{backend:<8} {label:<34} {wall:>8.3f} {msgs:>9} {share:>7.1%} "
                  f"{size:>8.2f} {msgs / wall:>9.3g}")
    print("share = (wall - wall with one signal at 10 Hz in memory) / wall; target: under 30% "
          "at the default rate")


if __name__ == "__main__":
    sys.exit(main())
