"""The fault and fuzz suites as a table: tried / clean / traceback / hang / other, for the
rastflow an interpreter has installed (this one by default, or an old commit's venv), so a
closing note can show the same cases before and after a change (issue 16).

Two parts:

* **fault suite**: ``tests/test_faults.py`` and the crafted-run-file tests of
  ``tests/test_replay.py`` of *this* checkout, each test in its own pytest process under
  ``--python`` with a 120 s limit; passed = clean; a failure whose output shows a
  traceback or a crash = traceback; no answer, or a subprocess timeout inside the test =
  hang; any other failure (a wrong exit code, a replaced file, an unreadable output, a
  command the old code lacks) = other.
* **fuzz campaign**: ``--cases`` inputs per format drawn (derandomized, so the same for
  every interpreter) from the strategies of ``tests/test_fuzz.py``, each run as its own
  ``rastflow`` process under ``--python`` with a 20 s limit: clean = exit 0-4 with at most
  one error line and no traceback; traceback = a traceback or a crash (negative exit code);
  hang = no answer in 20 s; other = more than one error line.

    python benchmarks/fault_table.py                        # this checkout
    python benchmarks/fault_table.py --python old/bin/python  # a venv of an old commit
    python benchmarks/fault_table.py --cases 20 --no-faults
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
from collections import Counter

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CLI = "import sys; from rastflow.cli import main; sys.exit(main())"
LIMIT_S = 20


def _env() -> dict:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    env["PYTHONSAFEPATH"] = "1"     # the tests run from this checkout: never import it from cwd
    env["RASTFLOW_BACKEND"] = "python"
    return env


_SUITE = ["tests/test_faults.py", "tests/test_replay.py"]
_NOT_FAULTS = ("msd_with", "white_noise", "scenario_is", "inputs_outside", "tampered",
               "failed_run", "file_without", "broken_embedded")   # replay's ordinary tests


def fault_suite(python: str) -> Counter:
    """Each test of the suite in its own pytest process with a time limit (an old build may
    hang inside C code, where no in-process timer reaches)."""
    listed = subprocess.run([python, "-m", "pytest", "-o", "addopts=", "-q", "--collect-only", "-p",
                             "no:cacheprovider", *_SUITE], cwd=ROOT, env=_env(),
                            capture_output=True, text=True, check=False).stdout
    ids = [line.strip() for line in listed.splitlines() if "::" in line
           and not any(k in line for k in _NOT_FAULTS)]
    out: Counter = Counter()
    for test_id in ids:
        out["tried"] += 1
        proc = subprocess.Popen([python, "-m", "pytest", "-o", "addopts=", "-q", "-x", "-p",
                                 "no:cacheprovider", test_id], cwd=ROOT, env=_env(),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                errors="replace", start_new_session=True)
        try:
            text, _ = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            text = None
        finally:   # the test's own processes too (an old build may leave a run going)
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait()
        if text is None:
            out["hang"] += 1
            continue
        if proc.returncode == 0:
            if " passed" in text:
                out["clean"] += 1
            else:
                out["tried"] -= 1
                out["skipped"] += 1
        elif "TimeoutExpired" in text:
            out["hang"] += 1
        elif any(w in text for w in ("Traceback (most recent call last)", "SystemError",
                                     "Segmentation", "returncode: -")):
            out["traceback"] += 1
        else:
            out["other"] += 1
    return out


def _fuzz_module():
    tests = os.path.join(ROOT, "tests")
    if tests not in sys.path:
        sys.path.insert(0, tests)       # test_fuzz imports the tests' own kit
    spec = importlib.util.spec_from_file_location("rf_fuzz", os.path.join(ROOT, "tests",
                                                                         "test_fuzz.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fuzz_cases(per_format: int) -> list[tuple[str, dict[str, str], list[str]]]:
    """(format, files to write over the base set, arguments) per case."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    fz = _fuzz_module()
    cases: list = []
    base = {n: textwrap.dedent(t).lstrip() for n, t in fz.FILES.items()}
    run = ["run", "main.yaml", "--t-end", "0.01", "-o", "o.mcap", "-q"]
    quick = settings(max_examples=per_format, deadline=None, derandomize=True, database=None)

    @quick
    @given(st.sampled_from(["main.yaml", "osc.yaml"]), st.data())
    def diagrams(which, data):
        cases.append(("diagram", {**base, which: data.draw(fz.mutated(fz.FILES[which]))}, run))

    @quick
    @given(st.sampled_from(["p.yaml", "s.yaml"]), st.data())
    def params(which, data):
        cases.append(("params/scenario", {**base, which: data.draw(fz.mutated(fz.FILES[which]))},
                      [*run, "--scenario", "s.yaml"]))

    @quick
    @given(st.data())
    def sweeps(data):
        cases.append(("sweep", {**base, "sweep.yaml": data.draw(fz.mutated(fz.SWEEP))},
                      ["sweep", "sweep.yaml", "--dry-run"]))

    @quick
    @given(st.lists(fz.SET_TEXT, min_size=1, max_size=3))
    def sets(values):
        args = list(run)
        for v in values:
            args += ["--set", v]
        cases.append(("--set", dict(base), args))

    for draw in (diagrams, params, sweeps, sets):
        draw()
    return cases


def run_case(python: str, files: dict[str, str], args: list[str]) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        for name, text in files.items():
            with open(os.path.join(tmp, name), "w", encoding="utf-8",
                      errors="surrogatepass") as fh:
                fh.write(text)
        try:
            proc = subprocess.run([python, "-c", CLI, *args], cwd=tmp, env=_env(),
                                  capture_output=True, text=True, timeout=LIMIT_S, check=False,
                                  errors="replace")
        except subprocess.TimeoutExpired:
            return "hang"
    if proc.returncode < 0 or proc.returncode > 4 or "Traceback" in proc.stderr:
        return "traceback"
    if proc.returncode:
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        if proc.returncode == 2 and lines and lines[0].startswith("Usage:"):
            return "clean"
        if len([line for line in lines if "error" in line.lower()]) > 1 or len(lines) > 2:
            return "other"
    return "clean"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--python", default=sys.executable,
                    help="the interpreter whose installed rastflow is tried (default: this one)")
    ap.add_argument("--cases", type=int, default=50, help="fuzz cases per format")
    ap.add_argument("--no-faults", action="store_true")
    ap.add_argument("--no-fuzz", action="store_true")
    a = ap.parse_args()
    python = a.python
    rows = []
    if not a.no_faults:
        c = fault_suite(python)
        rows.append(("fault suite (tests)", c))
    if not a.no_fuzz:
        by_format: dict[str, Counter] = {}
        for fmt, files, args in fuzz_cases(a.cases):
            c = by_format.setdefault(fmt, Counter())
            c["tried"] += 1
            c[run_case(python, files, args)] += 1
        rows += [(f"fuzz: {k}", v) for k, v in by_format.items()]
    version = subprocess.run([python, "-c", "import rastflow, os; print(os.path.dirname("
                              "os.path.dirname(rastflow.__file__)))"], capture_output=True,
                             text=True, check=False, env=_env()).stdout.strip()
    print(f"rastflow from: {version}")
    print("| suite | tried | clean | traceback | hang | other | skipped |")
    print("|---|---|---|---|---|---|---|")
    for name, c in rows:
        print(f"| {name} | {c['tried']} | {c['clean']} | {c['traceback']} | {c['hang']} | "
              f"{c['other']} | {c['skipped']} |")


if __name__ == "__main__":
    main()
