"""The command line: exit codes, one-line errors, summary, partial results on failure."""

import json
import os
import subprocess
import sys
import textwrap

import pytest
from click.testing import CliRunner

import rastflow
from rastflow.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")

RUNAWAY = textwrap.dedent("""\
    version: 1
    name: runaway
    blocks:
      - {id: x, type: integrator, initial: {x: 1.0}}
      - {id: g, type: gain, params: {k: 2000}}
    connections:
      - {from: x.y, to: g.u}
      - {from: g.y, to: x.u}
    simulation: {t_end: 2, dt: 1e-3, solver: rk4}
    """)


def invoke(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def test_run_writes_mcap_and_prints_summary(tmp_path):
    out = tmp_path / "msd.mcap"
    res = invoke("run", MSD, "-o", str(out), "--t-end", "1 s")
    assert res.exit_code == 0, res.output
    assert "Simulated 1 s of `mass_spring_damper`" in res.output
    assert "RHS evaluations" in res.output and str(out) in res.output
    result = rastflow.read_mcap(str(out))
    assert result.t[-1] == pytest.approx(1.0)
    assert result.status.state == "completed"


def test_run_json_summary(tmp_path):
    res = invoke("run", MSD, "-o", str(tmp_path / "a.mcap"), "--t-end", "0.5", "--json")
    assert res.exit_code == 0
    summary = json.loads(res.output)
    assert summary["status"] == "completed" and summary["stats"]["steps"] == 500


def test_invalid_diagram_exits_3_with_located_one_line_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\nblocks:\n  - {id: s, type: sprnig}\n")
    res = CliRunner().invoke(main, ["run", str(bad)])
    assert res.exit_code == 3
    line = res.output.strip()
    assert line.startswith(f"{bad}:3:") and "error:" in line and "did you mean `spring`" in line
    assert "Traceback" not in res.output and len(line.splitlines()) == 1


def test_bad_override_exits_3():
    res = CliRunner().invoke(main, ["check", MSD, "--set", "kk=3"])
    assert res.exit_code == 3
    assert "unknown diagram parameter `kk`" in res.output and "did you mean `k`" in res.output


def test_usage_error_exits_2():
    res = CliRunner().invoke(main, ["run", MSD, "--no-such-option"])
    assert res.exit_code == 2


def test_simulation_failure_exits_1_and_leaves_valid_partial_mcap(tmp_path):
    diagram = tmp_path / "runaway.yaml"
    diagram.write_text(RUNAWAY)
    out = tmp_path / "runaway.mcap"
    res = CliRunner().invoke(main, ["run", str(diagram), "-o", str(out)])
    assert res.exit_code == 1
    assert "became non-finite" in res.output and "`x.x`" in res.output
    result = rastflow.read_mcap(str(out))
    assert result.status.state == "failed"
    assert "non-finite" in result.status.reason
    # everything up to the failure is there: exp(2000 t) overflows near t = 0.35 s
    assert 0.2 < result.t[-1] < 0.5
    assert result.status.t_stop == pytest.approx(result.t[-1], abs=2e-3)


def test_interrupt_leaves_valid_mcap(tmp_path):
    out = str(tmp_path / "int.mcap")
    model = rastflow.load(MSD)

    def interrupt(fraction):
        if fraction > 0.3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        rastflow.simulate(model, out=out, progress=interrupt)
    result = rastflow.read_mcap(out)
    assert result.status.state == "interrupted"
    assert 2.5 < result.t[-1] < 4.0 and "Ctrl-C" in result.status.reason


def test_check_lists_blocks_in_execution_order():
    res = invoke("check", MSD)
    assert res.exit_code == 0
    assert "is valid: 4 blocks, 2 continuous states" in res.output
    assert res.output.index(" mass ") < res.output.index(" spring ")


def test_export_csv_reads_back_from_mcap(tmp_path):
    out = tmp_path / "msd.mcap"
    assert invoke("run", MSD, "-o", str(out), "--t-end", "0.01", "-q").exit_code == 0
    csv_path = tmp_path / "msd.csv"
    res = invoke("export", str(out), "-o", str(csv_path), "--signals", "mass.x,mass.v")
    assert res.exit_code == 0
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("t") and "mass.x" in lines[0] and "mass.v" in lines[0]
    assert len(lines) == 1 + 11
    first = lines[1].split(",")
    assert float(first[1]) == 0.1


def test_help_is_fast_and_imports_nothing_heavy():
    code = ("import sys, time; t=time.perf_counter(); from rastflow.cli import main; "
            "heavy=[m for m in ('numpy','scipy','networkx','pint','mcap','matplotlib') "
            "if m in sys.modules]; print(heavy)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.strip() == "[]", proc.stdout + proc.stderr
    exe = os.path.join(os.path.dirname(sys.executable), "rastflow")
    if os.path.exists(exe):
        proc = subprocess.run([exe, "--help"], capture_output=True, text=True)
        assert proc.returncode == 0 and "run" in proc.stdout


def test_an_unquoted_set_value_gets_a_hint_to_quote_it():
    from click.testing import CliRunner

    from rastflow.cli import main

    res = CliRunner().invoke(main, ["run", MSD, "--set", "damper.c=2", "N*s/m"])
    assert res.exit_code == 2
    assert "unexpected extra argument (N*s/m)" in res.output
    assert 'must be quoted, e.g. --set "tau=20 ms"' in res.output


def test_plot_in_pounds_of_a_force_says_lbf(tmp_path):
    from click.testing import CliRunner

    from rastflow.cli import main

    run = tmp_path / "m.mcap"
    assert CliRunner().invoke(main, ["run", MSD, "-o", str(run), "-q", "--t-end", "0.1"]
                              ).exit_code == 0
    res = CliRunner().invoke(main, ["plot", str(run), "spring.force", "--unit", "N:lbs",
                                    "-o", str(tmp_path / "p.png")])
    assert res.exit_code != 0 and "write `lbf` for a force" in res.output


def test_check_names_the_loop_the_diagrams_solver_runs():
    """`check`'s execution line speaks of the diagram's own solver (an rk4 diagram's text
    mentioned the compiled rosenbrock loop) and of discrete blocks only where there are."""
    pytest.importorskip("numba")
    from click.testing import CliRunner

    from rastflow.cli import main

    msd = CliRunner().invoke(main, ["check", MSD]).output
    line = next(x for x in msd.splitlines() if x.startswith("execution:"))
    assert "fixed-step rk4 loop" in line and "rosenbrock" not in line
    assert "discrete" not in line
    # what a run of it picks (the suite pins auto to python), then what numba would compile
    assert line.startswith("execution: backend auto -> python (RASTFLOW_BACKEND pins it); "
                           "with --backend numba: ")
    sec = os.path.join(ROOT, "diagrams", "secondary_control.yaml")
    out = CliRunner().invoke(main, ["check", sec, "--set", "controller_period=0.5 ms"]).output
    line = next(x for x in out.splitlines() if x.startswith("execution:"))
    assert "the rosenbrock loop compiled" in line
    assert "6 discrete blocks run inside the compiled rosenbrock loop" in line


def test_check_lists_event_modes_and_aligns_long_names():
    """The header counted event modes as discrete states no block listed; the table's
    columns drifted after a long type name."""
    from click.testing import CliRunner

    from rastflow.cli import main

    sec = os.path.join(ROOT, "diagrams", "secondary_control.yaml")
    out = CliRunner().invoke(main, ["check", sec]).output.splitlines()
    assert "0 discrete states, 3 event modes, 0 discrete rate(s)" in out[0]
    rows = [line for line in out[3:] if line[:5].strip().isdigit()]
    assert any("stop (event mode)" in r for r in rows)
    starts = {r.index("continuous") for r in rows}
    assert len(starts) == 1                      # the rate column lines up on every row


def test_inspect_lists_attachments_and_agrees_with_the_run_on_wall_time(tmp_path):
    import json as _json

    from click.testing import CliRunner

    from rastflow.cli import main

    run = tmp_path / "m.mcap"
    done = CliRunner().invoke(main, ["run", MSD, "-o", str(run), "--t-end", "0.5", "--json"])
    summary = _json.loads(done.output)
    text = CliRunner().invoke(main, ["inspect", str(run)]).output
    assert "attached   input/mass_spring_damper.yaml (" in text
    info = _json.loads(CliRunner().invoke(main, ["inspect", str(run), "--json"]).output)
    assert summary["wall_s"] == pytest.approx(info["status"]["wall_s"], abs=1e-4)


def test_heun_is_fixed_step_and_dt_with_an_adaptive_solver_is_refused(tmp_path):
    """`heun` was listed as fixed-step but ran adaptive and ignored --dt (issue 17 item 6):
    it now takes --dt; the adaptive pair is `heun_euler`, and --dt with it is an error."""
    import json as _json

    from click.testing import CliRunner

    from rastflow.cli import main

    out = str(tmp_path / "h.mcap")
    res = CliRunner().invoke(main, ["run", MSD, "--solver", "heun", "--dt", "2 ms",
                                    "--t-end", "1", "-o", out, "--json"])
    assert res.exit_code == 0, res.output
    stats = _json.loads(res.output)["stats"]
    assert stats["steps"] == 500 and stats["rhs_evals"] == 1000
    res = CliRunner().invoke(main, ["run", MSD, "--solver", "heun_euler", "--dt", "2 ms",
                                    "-o", str(tmp_path / "e.mcap")])
    assert res.exit_code == 2 and "--dt is the step of a fixed-step solver" in res.output
    assert not (tmp_path / "e.mcap").exists()


def test_the_summary_does_not_claim_scipy_rejected_no_step(tmp_path):
    """scipy's solvers do not report rejected steps; the summary said `0 rejected`
    (issue 17 item 8)."""
    from click.testing import CliRunner

    from rastflow.cli import main

    res = CliRunner().invoke(main, ["run", MSD, "--solver", "lsoda", "--t-end", "0.5",
                                    "-o", str(tmp_path / "l.mcap")])
    assert res.exit_code == 0 and "rejected steps not reported by scipy" in res.output
    res = CliRunner().invoke(main, ["run", MSD, "--solver", "dopri5", "--t-end", "0.5",
                                    "-o", str(tmp_path / "d.mcap")])
    assert " rejected, " in res.output and "not reported" not in res.output


def test_params_lists_every_name_set_takes_with_its_value_unit_note_and_uses():
    result = invoke("params", MSD)
    assert result.exit_code == 0, result.output
    lines = {line.split()[0]: line for line in result.output.splitlines()
             if line.startswith("  ") and line.split()}
    assert "100 N/m" in lines["k"] and "chosen: textbook example" in lines["k"]
    assert "used by spring.k" in lines["k"]
    assert "used by mass.x (initial)" in lines["x0"]
    assert "spring.x_rest" in lines and "simulation.t_end" in lines
    rows = json.loads(invoke("params", MSD, "--json").output)
    by_name = {r["name"]: r for r in rows}
    assert by_name["k"]["si"] == 100.0 and by_name["k"]["unit"] == "N/m"
    assert by_name["spring.k"]["via"] == "$k"
    # every listed name is one --set takes: a number in SI for each numeric one
    for row in rows:
        value = row["si"]
        if isinstance(value, float):
            rastflow.load(MSD, [f"{row['name']}={value}"])
    assert by_name["simulation.log.rate"]["written"] is None
    # a run setting as the file writes it, in SI with its unit; one not written is a default
    assert (by_name["simulation.dt"]["written"], by_name["simulation.dt"]["si"],
            by_name["simulation.dt"]["unit"]) == ("1 ms", 0.001, "s")
    assert by_name["simulation.atol"]["note"] == "default"
    assert "10 s" in lines["simulation.t_end"] and "default" in lines["simulation.atol"]


def test_the_setting_units_shown_are_the_ones_the_loader_converts_to():
    from rastflow.diagram.parse import LOG_KEYS, SIMULATION_KEYS
    from rastflow.solvers.settings import SETTING_UNITS

    loaded = {k: u for k, (kind, u) in SIMULATION_KEYS.items() if kind in ("time", "rate")}
    loaded.update({f"log_{k}": u for k, (kind, u) in LOG_KEYS.items() if kind == "rate"})
    assert SETTING_UNITS == loaded


def test_params_of_an_expression_lists_its_constants(files):
    doc = files.write("e.yaml", """
        version: 1
        blocks:
          - {id: x, type: constant, params: {value: 2, unit: m}}
          - {id: f, type: expr, params: {expr: "k*x", inputs: "x [m]", k: 3 N/mm}}
        connections:
          - {from: x.y, to: f.x}
        simulation: {solver: rk4, dt: 0.1, t_end: 0.2}
    """)
    rows = {r["name"]: r for r in json.loads(invoke("params", doc.path, "--json").output)}
    assert rows["f.k"]["si"] == 3000.0 and rows["f.k"]["unit"] == "kg/s**2"
    assert "f.constants" not in rows


def test_a_closed_pipe_ends_quietly():
    """`rastflow check d.yaml | head -1`: no "error: Broken pipe" on stderr."""
    exe = os.path.join(os.path.dirname(sys.executable), "rastflow")
    proc = subprocess.run(f"{exe} check {MSD} | head -1",
                          shell=True, capture_output=True, text=True, timeout=120)
    assert proc.stdout.startswith(MSD) and "Broken pipe" not in proc.stderr


def test_a_bare_number_over_a_value_in_lbf_is_noted_on_stderr(tmp_path):
    doc = tmp_path / "d.yaml"
    with open(MSD) as f:
        doc.write_text(f.read().replace('k: {value: "100 N/m"', 'k: {value: "0.5 lbf/in"'))
    out = str(tmp_path / "o.mcap")
    res = CliRunner().invoke(main, ["run", str(doc), "-o", out, "--t-end", "10 ms",
                                    "--set", "k=80"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert ('note: command line (--set k=80): a number without a unit is read in SI units '
            '(here 80 = 0.4568 lbf/in; not in lbf/in, as the diagram writes `k`); write '
            '"k=80 lbf/in" if lbf/in was meant') in res.stderr
    quiet = CliRunner().invoke(main, ["run", str(doc), "-o", out, "--t-end", "10 ms",
                                      "--set", "k=80", "-q"], catch_exceptions=False)
    assert quiet.exit_code == 0 and quiet.output == ""
    fine = CliRunner().invoke(main, ["run", MSD, "-o", out, "--t-end", "10 ms",
                                     "--set", "k=80"], catch_exceptions=False)
    assert fine.exit_code == 0 and "note:" not in fine.stderr     # k is written in N/m
    for command in (["check"], ["params"], ["graph", "-q"]):
        shown = CliRunner().invoke(main, command + [str(doc), "--set", "k=80"],
                                   catch_exceptions=False)
        assert shown.exit_code == 0, shown.output
        assert ("note:" in shown.stderr) is (command[-1] != "-q"), (command, shown.stderr)


def test_debug_shows_the_traceback_and_keeps_the_exit_code(tmp_path):
    """`rastflow --debug run` on a bad diagram: the traceback, then the same one-line error
    and exit 3 as without --debug (it exited 1, the uncaught exception's code)."""
    doc = tmp_path / "typo.yaml"
    doc.write_text("version: 1\nblocks:\n  - {id: a, type: sprng}\n")
    out = tmp_path / "t.mcap"
    cli = [sys.executable, "-c", "import sys; from rastflow.cli import main; sys.exit(main())"]
    plain = subprocess.run(cli + ["run", str(doc), "-o", str(out)], capture_output=True,
                           text=True, timeout=120)
    debug = subprocess.run(cli + ["--debug", "run", str(doc), "-o", str(out)],
                           capture_output=True, text=True, timeout=120)
    assert plain.returncode == debug.returncode == 3, (plain.stderr, debug.stderr)
    assert "Traceback (most recent call last)" in debug.stderr
    assert "Traceback" not in plain.stderr
    assert debug.stderr.strip().splitlines()[-1] == plain.stderr.strip()
    assert not out.exists()


def test_a_run_on_a_terminal_says_when_numba_compiles(tmp_path, monkeypatch):
    """The first run of a diagram structure compiles it (seconds to a minute of silence on
    a new machine): on a terminal `run` says so as numba starts; a run that finds the code
    cached says nothing, nor does a quiet one."""
    pytest.importorskip("numba")
    from rastflow.cli import common
    from rastflow.codegen import jit

    monkeypatch.setattr(common, "on_terminal", lambda: True)
    # nothing cached yet, on disk or in this process (an earlier test may have loaded it)
    monkeypatch.setenv("RASTFLOW_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(jit, "_LOADED", {})
    args = ["run", MSD, "--backend", "numba", "--t-end", "0.05", "-o", str(tmp_path / "a.mcap")]
    first = CliRunner().invoke(main, args)
    assert first.exit_code == 0, first.output
    notes = [line for line in first.stderr.splitlines() if line.startswith("note: ")]
    assert notes == [f"note: {common.COMPILE_NOTICES['model']}"], first.stderr
    again = CliRunner().invoke(main, args)
    assert again.exit_code == 0 and "numba is compiling" not in again.stderr
    monkeypatch.setenv("RASTFLOW_CACHE", str(tmp_path / "cache2"))
    monkeypatch.setattr(jit, "_LOADED", {})
    quiet = CliRunner().invoke(main, [*args, "-q"])
    assert quiet.exit_code == 0 and quiet.stderr == ""
