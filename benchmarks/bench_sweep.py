"""The sweep engine's speed: the 64-point MIL-R-85111A envelope on 1 and 2 local workers, on
a Dask LocalCluster(2) and as a shell loop of ``rastflow run``, side by side in one run.

    python benchmarks/bench_sweep.py            # the grid inside the spec, then all 64 points
    python benchmarks/bench_sweep.py --quick    # only the grid points inside the spec
    python benchmarks/bench_sweep.py --quick --larger 16   # and 256 points on 2 workers

The full grid holds runs far outside the specification (4000 lbf at 18 ft/s is 1.8 times
its tension x speed), where the supply pressure falls to the accumulator's precharge and
the run is busy with its events (70-94 s when every event step went back to Python, 1-4 s
since the compiled loops apply them; 2-core VM, load about 1), so the scaling is measured
first on the points inside the specification, then on the whole grid.

Every executor's wall time includes starting its workers (the pool's forkserver and
processes, the Dask cluster) and their first load of the model; the numba cache is warmed
first, so no row pays a compile. The shell loop runs ``rastflow run`` (a new process each:
imports, load, compile, the run, an MCAP file) on the first ``--shell`` rows and is scaled
to the whole grid by its mean. Overhead per run = (wall x workers - sum of the runs' own
wall times) / N, the time a run costs beyond itself; it is also given inside the run phase
alone (the executor from start to stop, without the fixed cost of planning and of the
outputs).
Targets (issue 12): 2 workers >= 1.8x one worker, Dask within 15 % of the local pool,
overhead < 5 % of a run, the sweep >= 5x the shell loop. Beside the first, the host's own
speed-up on two copies of fixed CPU work (the pure-Python RK4 of benchmarks/peers.py, at
the start and at the end, their mean): the bound no pool can beat on this machine.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from rastflow.runs.design import design_rows  # noqa: E402
from rastflow.runs.executors import LocalPool, make_executor  # noqa: E402
from rastflow.runs.sweep import run_sweep  # noqa: E402
from rastflow.runs.sweep_file import load_sweep  # noqa: E402

ENVELOPE = os.path.join(ROOT, "diagrams", "sweeps", "mil_envelope.yaml")


def _variant(kind: str) -> str:
    """A sweep file in a temporary folder (its paths made absolute), removed after: ``spec``,
    the grid points inside the specification's envelope, tension x peak speed <= 40,000
    lbf ft/s (Table 1: 3000 x 13.3, 3500 x 11.4, 4000 x 10), as a list design."""
    with open(ENVELOPE, encoding="utf-8") as fh:
        text = fh.read()
    if kind == "spec":
        rows = [dict(r.written) for r in design_rows(load_sweep(ENVELOPE))]
        keep = [r for r in rows if float(r["tension_set"].split()[0])
                * float(r["v_peak"].split()[0]) <= 40_000.0]
        ts = ", ".join(f'"{r["tension_set"]}"' for r in keep)
        vs = ", ".join(f'"{r["v_peak"]}"' for r in keep)
        text = text.replace("design: grid", "design: list")
        text = text.replace("{start: 850 lbf, stop: 4000 lbf, num: 8}", f"{{values: [{ts}]}}")
        text = text.replace("{start: 6 ft/s, stop: 18 ft/s, num: 8}", f"{{values: [{vs}]}}")
    for key in ("diagram: ../", "scenario: ../", "table: "):
        folder = os.path.dirname(ENVELOPE)
        text = text.replace(key, key.split(" ")[0] + " " + folder + "/"
                            + ("../" if key.endswith("../") else ""))
    if kind.startswith("larger"):
        # a K x K grid wholly inside the specification (3000 lbf x 13.3 ft/s is its corner)
        k = int(kind[len("larger"):])
        text = text.replace("{start: 850 lbf, stop: 4000 lbf, num: 8}",
                            f"{{start: 850 lbf, stop: 3000 lbf, num: {k}}}")
        text = text.replace("{start: 6 ft/s, stop: 18 ft/s, num: 8}",
                            f"{{start: 6 ft/s, stop: 13.3 ft/s, num: {k}}}")
    path = os.path.join(tempfile.mkdtemp(prefix="rastflow-bench-"), f"{kind}.yaml")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    return path


def _cold_pools() -> None:
    """Stop this process's forkserver (the pools' workers fork from it, see
    rastflow.runs.preload), so that every executor measured pays its own start, as a new
    ``rastflow sweep`` process does. (Benchmark only: a private multiprocessing call.)"""
    import multiprocessing.forkserver as fs

    stop = getattr(getattr(fs, "_forkserver", None), "_stop", None)
    if stop is not None:
        stop()


def timed(label: str, sweep_file: str, executor, workers: int) -> dict:
    out = tempfile.mkdtemp(prefix="rastflow-bench-sweep-")
    _cold_pools()
    t0 = time.perf_counter()
    try:
        if callable(executor):
            executor = executor()
        outcome = run_sweep(sweep_file, out=out, executor=executor)
        wall = time.perf_counter() - t0
    finally:
        if executor is not None and not callable(executor):
            executor.close()
        shutil.rmtree(out, ignore_errors=True)
    df = outcome.table
    own = float(df["wall_s"].sum())
    n = len(df)
    overhead = (wall * workers - own) / n
    ph = outcome.phases
    in_runs = (ph["runs"] * workers - own) / n
    print(f"{label:<22} {wall:7.1f} s wall  {n} runs  own {own / n * 1e3:6.0f} ms/run  "
          f"overhead {overhead * 1e3:6.0f} ms/run ({overhead / (own / n):5.1%}); phases: "
          f"plan {ph['plan']:.1f} s, runs {ph['runs']:.1f} s (overhead inside "
          f"{in_runs * 1e3:.0f} ms/run, {in_runs / (own / n):.1%}), outputs "
          f"{ph['outputs']:.1f} s; failed {outcome.failed}", flush=True)
    return {"wall": wall, "own": own / n, "overhead": overhead, "table": df,
            "in_runs": in_runs}


def shell_loop(sweep_file: str, count: int) -> float:
    spec = load_sweep(sweep_file)
    rows = design_rows(spec)[:count]
    exe = os.path.join(os.path.dirname(sys.executable), "rastflow")
    tmp = tempfile.mkdtemp(prefix="rastflow-bench-shell-")
    walls = []
    try:
        for row in rows:
            cmd = [exe, "run", spec.diagram, "--seed", str(row.seed), "--quiet",
                   "-o", os.path.join(tmp, "run.mcap")]
            if spec.scenario:
                cmd += ["--scenario", spec.scenario]
            for s in tuple(spec.sets) + tuple(row.overrides()):
                cmd += ["--set", s]
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True)
            walls.append(time.perf_counter() - t0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    mean = sum(walls) / len(walls)
    print(f"{'shell loop':<22} {mean:7.2f} s per `rastflow run` (mean of {len(walls)})",
          flush=True)
    return mean


def _pure_rk4(_index: int) -> float:
    """One fixed piece of CPU work (the pure-Python RK4 of the winch servo, 10 s simulated)
    and its wall time, in a worker process."""
    import peers

    return peers.rk4_pure(10.0, 1e-4).wall


def host_parallelism() -> float:
    """How much faster this host runs two copies of the same CPU-bound work at once than
    one after the other: the bound on "2 workers vs 1" that no pool can beat (2.0 on two
    idle cores; less where the VM's two vCPUs share a core or the host is busy). Fresh
    spawned processes, nothing of rastflow in them."""
    import multiprocessing

    here = os.path.dirname(os.path.abspath(__file__))
    if here not in sys.path:            # peers.py, for the spawned workers (which get
        sys.path.insert(0, here)        # this sys.path); once, though called twice
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:
        pool.map(_pure_rk4, range(2))                 # start both, warm their imports
        alone = sum(pool.apply(_pure_rk4, (i,)) for i in range(2))
        t0 = time.perf_counter()
        pool.map(_pure_rk4, range(2), chunksize=1)
        together = time.perf_counter() - t0
    speedup = alone / together
    print(f"host: two pure-Python RK4 runs one after the other {alone:.2f} s, at once "
          f"{together:.2f} s: parallel speed-up {speedup:.2f} (2.00 on two free cores)",
          flush=True)
    return speedup


def compare(label: str, sweep_file: str, dask_too: bool) -> dict:
    print(f"--- {label}", flush=True)
    one = timed("local pool, 1 worker", sweep_file, lambda: LocalPool(1), 1)
    two = timed("local pool, 2 workers", sweep_file, lambda: LocalPool(2), 2)
    dask = (timed("Dask LocalCluster(2)", sweep_file, lambda: make_executor(dask="local:2"), 2)
            if dask_too else None)
    same = all(one["table"][c].equals(two["table"][c]) for c in one["table"].columns
               if c != "wall_s")
    slowest = one["table"]["wall_s"].max()
    print(f"slowest run {slowest:.1f} s of {one['own'] * len(one['table']):.1f} s in all; "
          f"tables 1 vs 2 workers identical (timing aside): {same}", flush=True)
    return {"one": one, "two": two, "dask": dask}


def ratios(label: str, r: dict, shell_per_run: float, host: float) -> None:
    one, two, dask = r["one"], r["two"], r["dask"]
    n = len(two["table"])
    print(f"{label}: 2 workers vs 1 {one['wall'] / two['wall']:.2f}x (target >= 1.8x; the "
          f"host's own speed-up {host:.2f}x); "
          + (f"Dask(2) vs pool(2) {dask['wall'] / two['wall']:.2f}x wall (target <= 1.15x); "
             if dask else "")
          + f"overhead {two['overhead'] / two['own']:.1%} of a run (target < 5 %; inside "
          f"the run phase {two['in_runs'] / two['own']:.1%}); "
          f"sweep(2) vs shell loop {shell_per_run * n / two['wall']:.1f}x (target >= 5x)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="only the grid points inside the specification")
    ap.add_argument("--shell", type=int, default=6, help="rows run as a shell loop")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--larger", type=int, default=0, metavar="K",
                    help="also a K x K grid inside the specification on 2 workers: how the "
                         "overhead per run falls as the fixed costs spread over more runs")
    args = ap.parse_args()
    made = [_variant("spec")]
    if args.larger:
        made.append(_variant(f"larger{args.larger}"))
    try:
        print(f"machine: {os.cpu_count()} cores, load average "
              f"{' '.join(f'{x:.2f}' for x in os.getloadavg())} at start", flush=True)
        host = [host_parallelism()]
        # warm the numba cache and this process's imports
        timed("warm-up (in-process)", made[0], make_executor(jobs=1), 1)
        results = {"inside the spec": compare(
            f"the {len(design_rows(load_sweep(made[0])))} grid points inside the "
            f"specification (T x v <= 40,000 lbf ft/s)", made[0], not args.no_dask)}
        if not args.quick:
            results["full grid"] = compare("the full 64-point grid", ENVELOPE,
                                           not args.no_dask)
        larger = None
        if args.larger:
            print(f"--- a {args.larger} x {args.larger} grid inside the specification",
                  flush=True)
            larger = timed("local pool, 2 workers", made[1], lambda: LocalPool(2), 2)
        shell = shell_loop(made[0], args.shell)
        host.append(host_parallelism())
        print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} at the end")
        print()
        for label, r in results.items():
            ratios(label, r, shell, sum(host) / len(host))
        if larger is not None:
            n = len(larger["table"])
            print(f"{n} runs inside the spec on 2 workers: overhead "
                  f"{larger['overhead'] / larger['own']:.1%} of a run (target < 5 %; inside "
                  f"the run phase {larger['in_runs'] / larger['own']:.1%})")
    finally:
        for path in made:
            shutil.rmtree(os.path.dirname(path), ignore_errors=True)


if __name__ == "__main__":
    main()
