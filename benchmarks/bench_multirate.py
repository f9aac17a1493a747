"""What a 2 kHz discrete controller costs over a stiff plant, against the same plant with the
controller continuous.

Run:  python benchmarks/bench_multirate.py [--quick] [--rtol 1e-6] [--backends auto,python]

Model: ``diagrams/benchmarks/stiff_servo_pi.yaml`` (winch servo plus a 0.1 ms motor
pressure lag; Jacobian eigenvalue spread 1.6e4), its ``pi`` controller continuous
(``pi_period=0``) or discrete (``--set "pi_period=0.5 ms"``). t_end 2 s (``--quick``: 0.2 s).

Prints, measured in one run:

1. for ``rosenbrock`` (ROS34PW2, the native stiff solver) and ``dopri5``, per evaluation
   backend: steps, rejected steps, RHS evaluations, Jacobian evaluations, LU
   factorisations, wall time, F(t_end) and its error against the exact solution
   (``peers.stiff_reference``: matrix exponentials, hit by hit when discrete), with the
   controller continuous and discrete, and the discrete/continuous ratios. The requirement:
   the discrete run costs at most 1.5x the RHS evaluations of the continuous one. "floor"
   is the evaluations of one step per sample interval (``n_hits`` steps of 4 RHS
   evaluations for ROS34PW2, 6 plus the derivative recomputed after each hit for Dopri5):
   no solver that stops at every hit can do less. Rows whose F error exceeds 1e-4 of |F|
   are marked WRONG;
2. an rtol sweep of both solvers (first backend), continuous vs discrete, showing where the
   discrete run's work goes (steps per sample interval) and what accuracy it buys;
3. for contrast, the scipy reference drivers ``lsoda`` and ``bdf``, which restart from
   scratch (new step size, new Jacobian, order 1) at every sample hit.

Timings are single runs after an untimed warm-up run (numba compilation). Runs log one
signal at 10 Hz.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import rastflow

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)

import peers  # noqa: E402 - the sibling module, after the path is set
from bench_solvers import backend_name, versions  # noqa: E402

DIAGRAM = os.path.join(ROOT, "diagrams", "benchmarks", "stiff_servo_pi.yaml")
PERIOD = 5e-4            # 2 kHz
LIMIT = 1.5              # the requirement on the RHS-evaluation ratio
WRONG_REL = 1e-4         # |F error| / |F| above which a row is marked WRONG
#: RHS evaluations of one step that starts at a sample hit (the derivative there is new).
EVALS_PER_HIT_STEP = {"rosenbrock": 4, "dopri5": 7}
SWEEP_RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)


class Case:
    """One (controller mode, backend) model with its exact F(t_end)."""

    def __init__(self, period: float, backend: str, t_end: float):
        self.period = period
        self.mode = "discrete 2 kHz" if period > 0 else "continuous"
        self.model = rastflow.load(DIAGRAM, overrides=[f"pi_period={period!r}",
                                                       f"simulation.backend={backend}"])
        self.reference = peers.stiff_reference(t_end, period)
        self.warm: set[str] = set()

    def run(self, solver: str, t_end: float, rtol: float) -> dict:
        if solver not in self.warm:
            rastflow.simulate(self.model, t_end=0.01, solver=solver, rtol=rtol,
                              log_rate=100.0, log_signals=["cable.y"])
            self.warm.add(solver)
        start = time.perf_counter()
        result = rastflow.simulate(self.model, t_end=t_end, solver=solver, rtol=rtol,
                                   log_rate=10.0, log_signals=["cable.y"])
        wall = time.perf_counter() - start
        row = dict(result.status.stats)
        row["wall"] = wall
        row["F"] = float(result["cable.y"][-1])
        row["err"] = abs(row["F"] - self.reference)
        row["wrong"] = row["err"] > WRONG_REL * abs(self.reference)
        return row


HEADER = (f"{'solver [backend]':<26} {'controller':<15} {'steps':>7} {'rej':>4} "
          f"{'RHS evals':>10} {'Jacs':>6} {'LUs':>7} {'wall s':>8} {'F(t_end) N':>13} "
          f"{'|error| N':>10}")


def fmt(label: str, mode: str, row: dict) -> str:
    flag = "  WRONG" if row["wrong"] else ""
    return (f"{label:<26} {mode:<15} {row['steps']:>7} {row['rejected']:>4} "
            f"{row['rhs_evals']:>10} {int(row['jac_evals']):>6} {int(row['lu_decomps']):>7} "
            f"{row['wall']:>8.3f} {row['F']:>13.6f} {row['err']:>10.2e}{flag}")


def table_cost(backends: list[str], t_end: float, rtol: float) -> dict[str, float]:
    """Table 1; returns the RHS-evaluation ratio per ``solver [backend]``."""
    n_hits = round(t_end / PERIOD)
    print(f"== stiff servo + PI, t_end = {t_end:g} s, rtol {rtol:g}: controller continuous "
          f"vs discrete at 2 kHz ({n_hits} sample hits) ==")
    print(HEADER)
    ratios = {}
    for backend in backends:
        cont, disc = Case(0.0, backend, t_end), Case(PERIOD, backend, t_end)
        name = backend_name(cont.model, backend)
        tag = f"{backend}->{name}" if name != backend else backend
        for solver in ("rosenbrock", "dopri5"):
            label = f"{solver} [{tag}]"
            row_c = cont.run(solver, t_end, rtol)
            row_d = disc.run(solver, t_end, rtol)
            print(fmt(label, cont.mode, row_c))
            print(fmt(label, disc.mode, row_d))
            ratio = row_d["rhs_evals"] / row_c["rhs_evals"]
            floor = n_hits * EVALS_PER_HIT_STEP[solver]
            verdict = "ok" if ratio <= LIMIT else f"above {LIMIT}"
            print(f"{'':<26} {'ratio d/c':<15} {row_d['steps'] / row_c['steps']:>7.2f} "
                  f"{'':>4} {ratio:>10.2f} {'':>6} {'':>7} "
                  f"{row_d['wall'] / row_c['wall']:>8.2f}   RHS-eval ratio {verdict}; "
                  f"floor {floor} evals = {floor / row_c['rhs_evals']:.2f}x, "
                  f"{row_d['steps'] / n_hits:.1f} steps per sample interval")
            ratios[label] = ratio
    print(f"requirement: discrete RHS evals <= {LIMIT}x continuous; floor = one step per "
          "sample interval")
    return ratios


def table_sweep(backend: str, t_end: float) -> None:
    n_hits = round(t_end / PERIOD)
    print()
    print(f"== rtol sweep [{backend}]: where the discrete run's work goes ==")
    print(f"{'solver':<11} {'rtol':>7} {'cont evals':>11} {'cont |err| N':>13} "
          f"{'disc evals':>11} {'disc |err| N':>13} {'steps/interval':>15} {'ratio':>7}")
    cont, disc = Case(0.0, backend, t_end), Case(PERIOD, backend, t_end)
    for solver in ("rosenbrock", "dopri5"):
        for rtol in SWEEP_RTOLS:
            row_c, row_d = cont.run(solver, t_end, rtol), disc.run(solver, t_end, rtol)
            print(f"{solver:<11} {rtol:>7.0e} {row_c['rhs_evals']:>11} {row_c['err']:>13.2e} "
                  f"{row_d['rhs_evals']:>11} {row_d['err']:>13.2e} "
                  f"{row_d['steps'] / n_hits:>15.2f} "
                  f"{row_d['rhs_evals'] / row_c['rhs_evals']:>7.2f}")


def table_scipy(backend: str, t_end: float, rtol: float) -> None:
    print()
    print(f"== contrast: scipy reference drivers, which restart at every hit "
          f"[{backend}], rtol {rtol:g} ==")
    print(HEADER)
    cont, disc = Case(0.0, backend, t_end), Case(PERIOD, backend, t_end)
    for solver in ("lsoda", "bdf"):
        row_c, row_d = cont.run(solver, t_end, rtol), disc.run(solver, t_end, rtol)
        print(fmt(solver, cont.mode, row_c))
        print(fmt(solver, disc.mode, row_d))
        ratio = row_d["rhs_evals"] / row_c["rhs_evals"]
        print(f"{'':<26} {'ratio d/c':<15} {row_d['steps'] / row_c['steps']:>7.2f} {'':>4} "
              f"{ratio:>10.2f} {'':>6} {'':>7} {row_d['wall'] / row_c['wall']:>8.2f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="t_end 0.2 s")
    ap.add_argument("--rtol", type=float, default=1e-6, help="relative tolerance (1e-6)")
    ap.add_argument("--backends", default="auto,python",
                    help="evaluation backends for table 1 (comma-separated; the first runs "
                         "tables 2 and 3)")
    args = ap.parse_args()
    t_end = 0.2 if args.quick else 2.0
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    print(versions())
    start = time.perf_counter()
    ratios = table_cost(backends, t_end, args.rtol)
    table_sweep(backends[0], t_end)
    table_scipy(backends[0], t_end, args.rtol)
    print()
    worst = max(ratios.items(), key=lambda kv: kv[1])
    print(f"largest RHS-evaluation ratio: {worst[0]} {worst[1]:.2f} "
          f"({'within' if worst[1] <= LIMIT else 'above'} the {LIMIT}x requirement)")
    print(f"total {time.perf_counter() - start:.0f} s")
    return 0 if all(math.isfinite(r) for r in ratios.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
