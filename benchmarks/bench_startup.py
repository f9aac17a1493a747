"""What users wait for around the compiled core (issue 14): whole-process commands, each
beside a reference measured in the same run.

Plain script, prints one table::

    python benchmarks/bench_startup.py            # the warm rows (~1 min)
    python benchmarks/bench_startup.py --quick    # the start-up rows only (~15 s)
    python benchmarks/bench_startup.py --cold     # also first runs on empty caches
    python benchmarks/bench_startup.py --all      # also report paper, legacy, load cell
    python benchmarks/bench_startup.py --compare  # also compare of the six RA diagrams (~2 min)

Every row is a whole process (``python -m`` of the installed ``rastflow`` command, or a
short script), timed by wall clock, best of ``--repeat`` (default 3) after one warm-up, so
numba's cache and pint's are warm unless the row says cold. The issue's targets are idle
figures on a 2-core machine; a loaded machine slows a row and its reference alike, so each
row is also printed as a ratio to the reference, the hand-written pure-Python RK4 of the
winch servo (``peers.rk4_pure``, 20 s at dt 1e-4), measured in the same run, and the
target is turned into the same ratio with the reference's idle time on that machine
(``REFERENCE_IDLE_S``, measured there). ``met`` compares the ratios.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)

import peers  # noqa: E402 - benchmarks/ on the path

#: the reference's wall time, idle, on the machine the issue's targets were set on (2 vCPU
#: Xeon VM; best of 3: 1.51 s at load 0.5 on 2026-12-23)
REFERENCE_IDLE_S = 1.51

RASTFLOW = [sys.executable, "-c", "import sys; from rastflow.cli import main; "
            "sys.argv[0] = 'rastflow'; sys.exit(main())"]


def _wall(argv: list[str], env: dict[str, str] | None = None, cwd: str | None = None) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode not in (0, 4):
        raise RuntimeError(f"{' '.join(argv[-6:])} failed ({done.returncode}): "
                           f"{done.stderr.strip()[-400:]}")
    return wall


def _best(argv, repeat: int, env=None, cwd=None, warm: bool = True) -> float:
    if warm:
        _wall(argv, env, cwd)
    return min(_wall(argv, env, cwd) for _ in range(repeat))


def reference(repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        peers.rk4_pure(20.0, 1e-4)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the start-up rows")
    ap.add_argument("--cold", action="store_true",
                    help="also the first run of the main job on an empty cache")
    ap.add_argument("--all", action="store_true",
                    help="also report paper, a legacy case and a load-cell case")
    ap.add_argument("--compare", action="store_true",
                    help="also `rastflow compare` of the six RA diagrams (42 runs), once")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    out = tempfile.mkdtemp(prefix="rastflow-bench-startup-")
    env = dict(os.environ)
    env.pop("RASTFLOW_BACKEND", None)
    msd = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")
    ra = os.path.join(ROOT, "diagrams", "secondary_control.yaml")
    mcap = os.path.join(out, "run.mcap")

    rows: list[tuple[str, float, float]] = []   # (what, seconds, target idle seconds)
    ref = reference(args.repeat)

    def row(what: str, argv, target: float, **kw) -> None:
        seconds = _best(argv, args.repeat, env=kw.get("env", env), warm=kw.get("warm", True))
        rows.append((what, seconds, target))
        print(f"  {what}: {seconds:.2f} s", file=sys.stderr, flush=True)

    row("run mass_spring_damper (auto)", RASTFLOW + ["run", msd, "-o", mcap, "-q"], 0.4)
    row("run mass_spring_damper (python)",
        RASTFLOW + ["run", msd, "-o", mcap, "-q", "--backend", "python"], 0.4)
    row("import rastflow.cli (rastflow --help)", RASTFLOW + ["--help"], 0.2)
    if not args.quick:
        row("README main job: run secondary_control.yaml, warm",
            RASTFLOW + ["run", ra, "-o", mcap, "-q"], 1.5)
    if args.cold:
        cold = dict(env, RASTFLOW_CACHE=os.path.join(out, "cold-cache"))

        def first_run() -> float:
            shutil.rmtree(cold["RASTFLOW_CACHE"], ignore_errors=True)
            return _wall(RASTFLOW + ["run", ra, "-o", mcap, "-q"], cold)

        seconds = min(first_run() for _ in range(max(1, args.repeat - 1)))
        rows.append(("README main job, first run of its diagram (its functions compiled; "
                     "the solver loops cached from an earlier run)", seconds, 8.0))
        # nothing cached at all, as on a fresh clone: numba's cache of the loops too
        fresh = dict(cold, NUMBA_CACHE_DIR=os.path.join(out, "cold-numba"))
        shutil.rmtree(fresh["NUMBA_CACHE_DIR"], ignore_errors=True)
        shutil.rmtree(cold["RASTFLOW_CACHE"], ignore_errors=True)
        seconds = _wall(RASTFLOW + ["run", ra, "-o", mcap, "-q"], fresh)
        rows.append(("README main job, first run with nothing cached (fresh clone: the "
                     "loops compiled too, once per installation, in a second process)",
                     seconds, 8.0))
        # the same with the loops compiled in the run's own process, after its model (as
        # before rastflow.codegen.aside), side by side
        shutil.rmtree(fresh["NUMBA_CACHE_DIR"], ignore_errors=True)
        shutil.rmtree(cold["RASTFLOW_CACHE"], ignore_errors=True)
        seconds = _wall(RASTFLOW + ["run", ra, "-o", mcap, "-q"],
                        dict(fresh, RASTFLOW_COMPILE_ASIDE="0"))
        rows.append(("  the same, the loops compiled in the run's process "
                     "(RASTFLOW_COMPILE_ASIDE=0)", seconds, 8.0))
    if args.all:
        row("report paper (7 cases, 2 workers)",
            RASTFLOW + ["report", "paper", "-o", os.path.join(out, "paper"), "-q"], 5.0,
            warm=True)
        row("a legacy case (legacy_pump_control.yaml, table1_850)",
            RASTFLOW + ["run", os.path.join(ROOT, "diagrams", "legacy_pump_control.yaml"),
                        "--scenario", "table1_850", "-o", mcap, "-q"], 3.0)
        row("a load-cell case (secondary_load_cell.yaml)",
            RASTFLOW + ["run", os.path.join(ROOT, "diagrams", "secondary_load_cell.yaml"),
                        "-o", mcap, "-q"], 3.0)
    if args.compare:
        # once, no warm-up (two minutes a run); the numba cache is warm from the rows above
        # or an earlier run
        diagrams = [os.path.join(ROOT, "diagrams", name) for name in (
            "secondary_control.yaml", "legacy_pump_control.yaml", "legacy_no_accumulator.yaml",
            "legacy_scheduled.yaml", "secondary_load_cell.yaml", "secondary_kalman.yaml")]
        seconds = _wall(RASTFLOW + ["compare", *diagrams, "-o", os.path.join(out, "cmp"),
                                    "-q"], env)
        rows.append(("compare of the six RA diagrams (42 runs, 2 workers)", seconds, 45.0))
        print(f"  compare: {seconds:.2f} s", file=sys.stderr, flush=True)
    shutil.rmtree(out, ignore_errors=True)

    print(f"\nreference: pure-Python RK4 of the winch servo, 20 s at dt 1e-4: {ref:.2f} s "
          f"(idle on the target machine: {REFERENCE_IDLE_S:.2f} s)\n")
    print("| what | now s | now / ref | target s (idle) | target / ref | met |")
    print("|---|---:|---:|---:|---:|---|")
    for what, seconds, target in rows:
        now_ratio, target_ratio = seconds / ref, target / REFERENCE_IDLE_S
        met = "yes" if now_ratio <= target_ratio else "no"
        print(f"| {what} | {seconds:.2f} | {now_ratio:.2f} | {target:.1f} | "
              f"{target_ratio:.2f} | {met} |")


if __name__ == "__main__":
    main()
