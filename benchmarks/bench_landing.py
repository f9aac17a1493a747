"""The landing study's speed: the six conditions (600 landings) against issue 15's 60 s, 6b
and 6c timed separately, and one landing per condition compiled against the python backend.

    python benchmarks/bench_landing.py              # 6 x 100, then 6b and 6c (100 each)
    python benchmarks/bench_landing.py --runs 20    # a quicker study (the ratios as well)
    python benchmarks/bench_landing.py --no-extras  # only conditions 1-6

Every row is measured in this one run, on this machine, at its load (printed with the
table): the study through `rastflow.ra.landing_study.run_landing_study` on a local pool of
2 workers (warm numba cache: run it twice after a fresh clone), and per condition the wall
time of one simulated landing (seed 0, in-process, memory recorder) on the numba backend
and on the python backend, with their ratio.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DIAGRAM_DIR = os.path.join(ROOT, "diagrams", "landing")


def one_landing(condition: str, backend: str, repeat: int = 1) -> tuple[float, str]:
    import rastflow

    model = rastflow.load(os.path.join(DIAGRAM_DIR, "landing.yaml"),
                          scenario=os.path.join(DIAGRAM_DIR, "scenarios", f"c{condition}.yaml"))
    rastflow.simulate(model, seed=0, backend=backend)      # compile / warm up
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        rastflow.simulate(model, seed=0, backend=backend)
        best = min(best, time.perf_counter() - t0)
    return best, str(model.simulation.get("solver"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=100, help="landings per condition")
    ap.add_argument("--no-extras", action="store_true", help="skip 6b and 6c")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    from rastflow.ra.landing_study import run_landing_study

    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        main6 = run_landing_study(os.path.join(tmp, "main"), diagram_dir=DIAGRAM_DIR,
                                  runs=args.runs, jobs=args.jobs)
        wall6 = time.perf_counter() - t0
        extras = None
        if not args.no_extras:
            extras = run_landing_study(os.path.join(tmp, "extras"), diagram_dir=DIAGRAM_DIR,
                                       which="extras", runs=args.runs, jobs=args.jobs)
    n = 6 * args.runs
    target = 60.0 * n / 600
    print(f"\nconditions 1-6, {n} landings on {args.jobs} workers: {wall6:.1f} s "
          f"(target {target:.0f} s for {n}: ratio {wall6 / target:.2f})")
    rows = main6["conditions"] + (extras["conditions"] if extras else [])
    print(f"\n{'condition':<10} {'study wall [s]':>14} {'per landing [s]':>16} {'solver':>11}")
    for row in rows:
        print(f"{row['condition']:<10} {row['wall_s']:>14.1f} "
              f"{row['wall_per_landing_s']:>16.3f} {row['solver']:>11}")
    print("\none landing (seed 0), numba vs python backend, in-process")
    print(f"{'condition':<10} {'numba [s]':>10} {'python [s]':>11} {'python/numba':>13}")
    for row in rows:
        key = row["condition"]
        fast, _ = one_landing(key, "numba", repeat=3)
        slow, _ = one_landing(key, "python")
        print(f"{key:<10} {fast:>10.3f} {slow:>11.2f} {slow / fast:>13.0f}x")
    print(f"\nload average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
